"""A task's planner settings: how its planner copies differ from its world."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import mujoco

from mppi_gym.settings.checks import positive_or_none, settings
from mppi_gym.settings.engines import ENGINE_SETTINGS, MjxSettings, MujocoSettings, WarpSettings


def _option_fields() -> list[str]:
    return sorted(a for a in dir(mujoco.MjOption()) if not a.startswith("_"))


def _compiler_fields() -> list[str]:
    return sorted(a for a in dir(mujoco.MjSpec().compiler) if not a.startswith("_"))


@settings
class PlannerSettings:
    """How a task's planner copies differ from its world; every task ships its defaults.

    Attributes:
        options: MjOption fields set in the planner's model copies only, e.g. ``{"iterations":
            10}``; the world keeps the model's own.
        compiler: MjSpec compiler fields for the planner's copies only, e.g. ``{"fusestatic":
            True}``: joint-less bodies merged into their parents, the same dynamics with fewer
            kinematic-tree levels (each level is a GPU kernel launch).
        substeps: physics steps per control step in the planner's copies, whose time step
            becomes the control step / substeps; None: the task's own (the world's). Fewer
            steps are cheaper and coarser: e.g. 1 for a planner that must keep a real-time
            rate on a small CPU (contacts get softer where the solver's time constant is
            under two time steps).
        mujoco, mjx, warp: each engine's settings for this task's planner.
    """

    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    compiler: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    mujoco: MujocoSettings = dataclasses.field(default_factory=MujocoSettings)
    mjx: MjxSettings = dataclasses.field(default_factory=MjxSettings)
    warp: WarpSettings = dataclasses.field(default_factory=WarpSettings)
    substeps: int | None = None

    def __post_init__(self) -> None:
        positive_or_none("PlannerSettings", "substeps", self.substeps)
        if self.substeps is not None and "timestep" in self.options:
            raise ValueError("PlannerSettings: set substeps or options['timestep'], not both "
                             "(substeps sets the planner's time step to control step / substeps)")
        for what, given, valid in (("options", self.options, _option_fields()),
                                   ("compiler", self.compiler, _compiler_fields())):
            unknown = sorted(set(given) - set(valid))
            if unknown:
                kind = "mujoco.MjOption" if what == "options" else "MjSpec.compiler"
                raise ValueError(f"PlannerSettings.{what}: {', '.join(map(repr, unknown))} "
                                 f"{'is' if len(unknown) == 1 else 'are'} not a field of "
                                 f"{kind}; valid fields: {', '.join(valid)}")
        # Own copies: the caller's dicts may change later, these settings must not.
        object.__setattr__(self, "options", dict(self.options))
        object.__setattr__(self, "compiler", dict(self.compiler))

    def engine(self, name: str) -> Any:
        """The settings of the engine called ``name`` (mujoco, mjx or warp)."""
        if name not in ENGINE_SETTINGS:
            raise ValueError(f"unknown engine {name!r}; choose one of "
                             f"{', '.join(ENGINE_SETTINGS)}")
        return getattr(self, name)
