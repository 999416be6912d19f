"""Sampling planners on one base: :class:`SamplingPlanner` owns the engine, the noise, the warm
start, ``act`` / ``predict`` and the diagnostics; each planner module adds an update rule and
its settings."""

from collections.abc import Sequence
from typing import Any

from mppi_gym.planners.annealed import AnnealedMPPI, AnnealedSettings
from mppi_gym.planners.base import PlanUpdate, SamplingPlanner
from mppi_gym.planners.cem import CEM, CEMSettings
from mppi_gym.planners.external import FORMS, import_planner, is_planner_reference
from mppi_gym.planners.mppi import MPPI, MPPISettings
from mppi_gym.planners.ps import PredictiveSampling, PSSettings
from mppi_gym.planners.risk import RiskAwareMPPI, RiskSettings
from mppi_gym.settings import replace_from_strings

# The planners by the name a command line gives.
PLANNERS: dict[str, type[SamplingPlanner]] = {
    "mppi": MPPI, "ps": PredictiveSampling, "cem": CEM, "annealed": AnnealedMPPI,
    "risk": RiskAwareMPPI}


def planner_class(name: str) -> type[SamplingPlanner]:
    """The planner a command line names: a registered one (``mppi``, ``ps``, ``cem``,
    ``annealed``, ``risk``) or one defined outside the package, ``MODULE:CLASS`` or
    ``FILE.py:CLASS`` (:func:`~mppi_gym.planners.external.import_planner`); a ValueError
    listing the forms for anything else."""
    if name in PLANNERS:
        return PLANNERS[name]
    if is_planner_reference(name):
        return import_planner(name)
    raise ValueError(f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}, or "
                     f"name your own as {FORMS}")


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
           "RiskSettings", "SamplingPlanner", "import_planner",
           "is_planner_reference", "planner_class", "planner_settings_from_strings"]
