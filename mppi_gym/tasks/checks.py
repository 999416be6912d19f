"""Checks of task options and task code, so that a bad value (or a cost of the wrong shape)
fails where it is passed or built, with what to pass."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import numpy as np

from mppi_gym.engines.base import Trajectory

__all__ = ["check_cost_terms", "positive", "positive_range"]


def positive(name: str, value: Any) -> float:
    """``value`` as a float > 0; else a TypeError or ValueError naming ``name`` and the value."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    if not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return float(value)


def positive_range(name: str, value: Any) -> tuple[float, float]:
    """``value`` as a pair (low, high) with 0 < low <= high."""
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a pair (low, high) of numbers, got {value!r}") from None
    if not 0 < low <= high:
        raise ValueError(f"{name} must satisfy 0 < low <= high, got {value!r}")
    return low, high


def check_cost_terms(task: Any, num_samples: int, horizon: int) -> None:
    """Refuse a task's ``cost_terms`` that do not return a non-empty mapping of names to
    (K, T) real arrays for K = ``num_samples``, T = ``horizon``, or that are not pure
    ``jax.numpy``; the message names the task, the term and the shape got and expected.

    Nothing runs: the cost is traced with abstract arrays (``jax.eval_shape``), so this is
    cheap enough for every agent and world to call once when it is built. Without it, a
    (K,) term would be discounted over the samples (every rollout the same cost) and the
    other mistakes would surface as IndexError or a broadcasting error deep in the update.

    Raises:
        TypeError: not a mapping, a term that is not an array of real numbers, or NumPy
            (or Python control flow on values) inside ``cost_terms``.
        ValueError: an empty mapping, or a term of another shape than (K, T).
    """
    name = type(task).__name__
    k, t = int(num_samples), int(horizon)
    real = jax.dtypes.canonicalize_dtype(np.float64)  # float32 unless JAX's x64 is on
    traj = Trajectory(
        qpos=jax.ShapeDtypeStruct((k, t, task.nq), real),
        qvel=jax.ShapeDtypeStruct((k, t, task.nv), real),
        sensordata=jax.ShapeDtypeStruct((k, t, task.nsensordata), real),
        layout=task.layout,
    )
    controls = jax.ShapeDtypeStruct((k, t, task.nu), real)
    goal = jax.ShapeDtypeStruct((task.goal_dim,), real)
    try:
        terms = jax.eval_shape(task.cost_terms, traj, controls, goal)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError,
            jax.errors.TracerIntegerConversionError) as err:
        raise TypeError(
            f"{name}.cost_terms must be pure jax.numpy: it runs traced inside jax.jit, "
            "where NumPy calls (np.asarray, np.linalg, ...) and Python if/float() on the "
            f"trajectory fail; use jnp and jnp.where instead. JAX said: {err}") from err
    except Exception as err:
        err.add_note(f"(raised by {name}.cost_terms on a trajectory of K={k} rollouts of "
                     f"T={t} steps)")
        raise
    expected = f"a mapping of names to (K, T) = {(k, t)} arrays"
    if not isinstance(terms, Mapping):
        got = (f"one array of shape {terms.shape}" if isinstance(terms, jax.ShapeDtypeStruct)
               else type(terms).__name__)
        raise TypeError(f"{name}.cost_terms must return {expected}, got {got}")
    if not terms:
        raise ValueError(f"{name}.cost_terms returned no terms; it must return {expected}")
    for term, value in terms.items():
        if not isinstance(value, jax.ShapeDtypeStruct):
            raise TypeError(f"{name}.cost_terms term {term!r} is a "
                            f"{type(value).__name__}, not an array; it must return "
                            f"{expected}")
        if value.shape != (k, t):
            raise ValueError(f"{name}.cost_terms term {term!r} has shape {value.shape}, "
                             f"expected (K, T) = {(k, t)}: one cost per rollout and step")
        if not (np.issubdtype(value.dtype, np.floating)
                or np.issubdtype(value.dtype, np.integer) or value.dtype == np.bool_):
            raise TypeError(f"{name}.cost_terms term {term!r} has dtype {value.dtype}; "
                            "costs are real numbers")
