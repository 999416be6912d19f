"""Each engine's settings: ``mujoco`` (MuJoCo C), ``mjx`` and ``warp`` (MuJoCo Warp)."""

from __future__ import annotations

import math
from typing import Any

from mppi_gym.settings.checks import positive_or_none, settings


@settings
class MujocoSettings:
    """The ``mujoco`` engine (MuJoCo C through ``mujoco.rollout``).

    Attributes:
        nthread: worker threads; None: one per CPU core.
        budget_ms: a wall-clock budget [ms] for one rollout of the K samples, for a planner
            that must keep a rate: the engine's threads take slices of the samples in order,
            each its next slice only while that would end within the budget at its pace so
            far; the samples left out (a tail of the order) get weight zero. Each thread's
            first slice always runs. None: all K, always. With a budget a plan depends on the
            machine's speed, so runs are reproducible only without one.
        chunks: the number of slices of a budgeted rollout (at most K): smaller slices stop
            closer to the budget.
    """

    nthread: int | None = None
    budget_ms: float | None = None
    chunks: int = 12

    def __post_init__(self) -> None:
        positive_or_none("MujocoSettings", "nthread", self.nthread)
        if self.budget_ms is not None and not (math.isfinite(self.budget_ms)
                                               and self.budget_ms > 0):
            raise ValueError("MujocoSettings.budget_ms must be a positive number of "
                             f"milliseconds or None, got {self.budget_ms!r}")
        if self.chunks < 1:
            raise ValueError(f"MujocoSettings.chunks must be a positive int, got "
                             f"{self.chunks!r}")


@settings
class MjxSettings:
    """The ``mjx`` engine (MJX, pure JAX).

    Attributes:
        iterations, ls_iterations: constraint-solver (line-search) iterations per physics step
            in the engine's model copies; None keeps the model's own. Vmapped, every sample runs
            until the slowest has converged or the cap, so a small cap bounds the step time.
    """

    iterations: int | None = None
    ls_iterations: int | None = None

    def __post_init__(self) -> None:
        positive_or_none("MjxSettings", "iterations", self.iterations)
        positive_or_none("MjxSettings", "ls_iterations", self.ls_iterations)


@settings
class WarpSettings:
    """The ``warp`` engine (MuJoCo Warp, the horizon as one CUDA graph).

    Attributes:
        device: a Warp device (``"cuda:0"``, ``"cpu"``, ...); None: the first CUDA device, else
            Warp's CPU device (slow, for tests).
        nconmax: contacts per world to allocate (MuJoCo Warp pools nconmax x K for all worlds);
            None: enough for every contact the model can make (``contact_buffer_sizes``).
        njmax: constraint rows per world to allocate; None: as for nconmax.
        iterations, ls_iterations: constraint-solver (line-search) iterations per physics step;
            None keeps the model's own.
        graph_conditional: True runs the solver loop inside the CUDA graph until every world has
            converged; False always runs ``iterations`` iterations (with thousands of worlds one
            nearly always needs the most, so a small fixed count is often faster); None: MuJoCo
            Warp's choice.
        skip_unrecorded_sensors: physics steps whose sensors are not recorded (all but the first
            substep of each control step after the first) skip the sensor stages. Sensors do
            not feed back into the dynamics; models with sensor histories or plugins always
            run them.
    """

    device: str | None = None
    nconmax: int | None = None
    njmax: int | None = None
    iterations: int | None = None
    ls_iterations: int | None = None
    graph_conditional: bool | None = None
    skip_unrecorded_sensors: bool = True

    def __post_init__(self) -> None:
        for name in ("nconmax", "njmax", "iterations", "ls_iterations"):
            positive_or_none("WarpSettings", name, getattr(self, name))


EngineSettings = MujocoSettings | MjxSettings | WarpSettings
ENGINE_SETTINGS: dict[str, type[Any]] = {
    "mujoco": MujocoSettings,
    "mjx": MjxSettings,
    "warp": WarpSettings,
}
