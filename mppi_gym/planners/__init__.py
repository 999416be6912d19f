"""Sampling planners on one base: :class:`SamplingPlanner` owns the engine, the noise, the warm
start, ``act`` / ``predict`` and the diagnostics; each planner module adds an update rule and
its settings."""

from collections.abc import Sequence
from typing import Any

from mppi_gym.planners.annealed import AnnealedMPPI, AnnealedSettings
from mppi_gym.planners.base import PlanUpdate, SamplingPlanner
from mppi_gym.planners.cem import CEM, CEMSettings
from mppi_gym.planners.mppi import MPPI, MPPISettings
from mppi_gym.planners.ps import PredictiveSampling, PSSettings
from mppi_gym.planners.risk import RiskAwareMPPI, RiskSettings
from mppi_gym.settings import replace_from_strings

# The planners by the name a command line gives.
PLANNERS: dict[str, type[SamplingPlanner]] = {
    "mppi": MPPI, "ps": PredictiveSampling, "cem": CEM, "annealed": AnnealedMPPI,
    "risk": RiskAwareMPPI}



def planner_class(name: str) -> type[SamplingPlanner]:
    """The planner a command line names (``mppi``, ``ps``, ``cem``, ``annealed``, ``risk``);
    a ValueError listing them for any other name."""
    try:
        return PLANNERS[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}"
                         ) from None


def planner_settings_from_strings(name: str, items: Sequence[str]) -> Any:
    """The settings of planner ``name`` with ``KEY=VALUE`` items over its defaults, e.g.
    ``("elite_fraction=0.2",)`` for ``cem``; a ValueError naming the planner's fields for an
    unknown one."""
    cls = planner_class(name)
    try:
        return replace_from_strings(cls.Settings(), list(items))
    except ValueError as err:
        raise ValueError(f"planner {name!r}: {err}") from None


__all__ = ["CEM", "MPPI", "PLANNERS", "AnnealedMPPI", "AnnealedSettings", "CEMSettings",
           "MPPISettings", "PSSettings", "PlanUpdate", "PredictiveSampling", "RiskAwareMPPI",
           "RiskSettings", "SamplingPlanner", "planner_class", "planner_settings_from_strings"]
