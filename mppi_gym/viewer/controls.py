"""What a viewer's page asks of the running loop, handed from the page's threads to the loop's.

The page's callbacks (a web server's threads) only record requests in :class:`Controls`; the
loop that owns the world and the planner takes them between steps, so the world and the
planner are only ever touched by their own threads.

Cost weights: a task's weights are a frozen dataclass that the planner's jitted update (and
the world's jitted cost) read when JAX traces them, so a new value changes nothing until they
are traced again. :func:`apply_weights` puts the new weights on the task (shared by the world
and the planner) and clears JAX's caches (``jax.clear_caches``): every jitted function of the
process is traced and compiled again on its next call, reading the new weights. That takes
a second or two for the planner's update on a CPU, once per change.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import jax
import numpy as np

__all__ = ["Controls", "apply_weights", "weight_fields"]


class Controls:
    """Pause, step, reset, a new goal and new cost weights, asked for from any thread.

    Args:
        paused: start paused (the world waits for :meth:`request_step`).
    """

    def __init__(self, paused: bool = False) -> None:
        self._cond = threading.Condition()
        self._paused = bool(paused)
        self._steps = 0
        self._goal: np.ndarray | None = None
        self._weights: dict[str, float] | None = None
        self._reset = False
        self._stopped = False

    # ------------------------------------------------------------------ from the page

    def set_paused(self, paused: bool) -> None:
        with self._cond:
            self._paused = bool(paused)
            self._cond.notify_all()

    def request_step(self) -> None:
        """One world step while paused (ignored while running)."""
        with self._cond:
            if self._paused:
                self._steps += 1
            self._cond.notify_all()

    def request_goal(self, goal: Sequence[float]) -> None:
        """Plan for ``goal`` from the next step on (the newest request wins)."""
        with self._cond:
            self._goal = np.array(goal, dtype=np.float64)
            self._cond.notify_all()

    def request_weights(self, weights: Mapping[str, float]) -> None:
        """New values of some cost weights (merged with those not yet applied)."""
        with self._cond:
            self._weights = {**(self._weights or {}), **{k: float(v) for k, v in
                                                          weights.items()}}
            self._cond.notify_all()

    def request_reset(self) -> None:
        """Start the next episode."""
        with self._cond:
            self._reset = True
            self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()

    # ------------------------------------------------------------------ for the loop

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def stopped(self) -> bool:
        return self._stopped

    def take_goal(self) -> np.ndarray | None:
        with self._cond:
            goal, self._goal = self._goal, None
        return goal

    def take_weights(self) -> dict[str, float] | None:
        with self._cond:
            weights, self._weights = self._weights, None
        return weights

    def take_reset(self) -> bool:
        with self._cond:
            reset, self._reset = self._reset, False
        return reset

    def may_step(self, timeout: float) -> bool:
        """Whether the world may take a step now: running, or a step was asked for while
        paused (that request is used up). Otherwise waits up to ``timeout`` seconds for any
        request and returns False, so the loop can look at the others."""
        with self._cond:
            for waited in (False, True):
                if self._stopped:
                    return False
                if not self._paused:
                    return True
                if self._steps:
                    self._steps -= 1
                    return True
                if waited or self._goal is not None or self._weights is not None \
                        or self._reset:
                    return False
                self._cond.wait(timeout)
        return False


def weight_fields(weights: Any) -> dict[str, float]:
    """The numeric fields of a task's weights dataclass, by name (those a page can edit)."""
    if not dataclasses.is_dataclass(weights):
        return {}
    return {f.name: float(getattr(weights, f.name)) for f in dataclasses.fields(weights)
            if isinstance(getattr(weights, f.name), int | float)
            and not isinstance(getattr(weights, f.name), bool)}


def apply_weights(tasks: Iterable[Any], changes: Mapping[str, float]) -> Any:
    """Give ``tasks`` (the world's and the planner's task, usually one object) the weights
    with ``changes`` and make the jitted costs see them (see the module docstring).

    Returns the new weights. Raises ValueError for a field that is not a numeric weight or
    a value that is not finite, and whatever the weights' own checks raise; nothing changes
    then.
    """
    tasks = list({id(t): t for t in tasks}.values())
    if not tasks:
        raise ValueError("apply_weights needs at least one task")
    current = tasks[0].weights
    numeric = weight_fields(current)
    values: dict[str, Any] = {}
    for name, value in changes.items():
        if name not in numeric:
            raise ValueError(f"{type(current).__name__} has no numeric weight {name!r}; its "
                             f"weights: {', '.join(numeric) or 'none'}")
        if not math.isfinite(float(value)):
            raise ValueError(f"weight {name} must be a finite number, got {value!r}")
        old = getattr(current, name)
        values[name] = type(old)(round(value)) if isinstance(old, int) else float(value)
    new = dataclasses.replace(current, **values)
    for task in tasks:
        task.weights = new
    jax.clear_caches()  # the planner's update and the world's cost are traced again
    return new
