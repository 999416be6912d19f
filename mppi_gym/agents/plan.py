"""A plan's diagnostics and warm start, now in :mod:`mppi_gym.planners.plan`; kept here so
that older imports keep working."""

from mppi_gym.planners.plan import PlanDiagnostics, WarmStart

__all__ = ["PlanDiagnostics", "WarmStart"]
