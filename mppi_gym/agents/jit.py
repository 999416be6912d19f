"""How a planner's update is compiled, now in :mod:`mppi_gym.planners.jit`; kept here so that
older imports keep working."""

from mppi_gym.planners.jit import UPDATE_OUTPUTS, jit_update

__all__ = ["UPDATE_OUTPUTS", "jit_update"]
