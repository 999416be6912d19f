"""Sampling planners on one base: :class:`SamplingPlanner` owns the engine, the noise, the warm
start, ``act`` / ``predict`` and the diagnostics; each planner module adds an update rule and
its settings."""

from mppi_gym.planners.base import PlanUpdate, SamplingPlanner, planner_variants
from mppi_gym.planners.mppi import MPPI, MPPISettings

__all__ = ["MPPI", "MPPISettings", "PlanUpdate", "SamplingPlanner", "planner_variants"]
