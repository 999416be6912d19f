"""Sampling planners on one base: :class:`SamplingPlanner` owns the engine, the noise, the warm
start, ``act`` / ``predict`` and the diagnostics; each planner module adds an update rule and
its settings."""

from mppi_gym.planners.annealed import AnnealedMPPI, AnnealedSettings
from mppi_gym.planners.base import PlanUpdate, SamplingPlanner, planner_variants
from mppi_gym.planners.cem import CEM, CEMSettings
from mppi_gym.planners.mppi import MPPI, MPPISettings
from mppi_gym.planners.ps import PredictiveSampling, PSSettings
from mppi_gym.planners.risk import RiskAwareMPPI, RiskSettings

# The planners by the name a command line gives.
PLANNERS: dict[str, type[SamplingPlanner]] = {
    "mppi": MPPI, "ps": PredictiveSampling, "cem": CEM, "annealed": AnnealedMPPI,
    "risk": RiskAwareMPPI}

__all__ = ["CEM", "MPPI", "PLANNERS", "AnnealedMPPI", "AnnealedSettings", "CEMSettings",
           "MPPISettings", "PSSettings", "PlanUpdate", "PredictiveSampling", "RiskAwareMPPI",
           "RiskSettings", "SamplingPlanner", "planner_variants"]
