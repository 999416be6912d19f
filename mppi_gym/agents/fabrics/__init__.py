"""Optimization fabrics, the paper's motion-planning baseline, behind ``act`` / ``reset``.

fabrics runs in its own environment (``bash scripts/fabrics_env.sh``), as a planner process
that :class:`FabricsAgent` talks to; nothing here imports fabrics.
"""

from mppi_gym.agents.fabrics.agent import FabricsAgent, FabricsStep, fabrics_forward_kinematics
from mppi_gym.agents.fabrics.client import FabricsUnavailable, fabrics_python
from mppi_gym.agents.fabrics.problems import FabricsProblem, problem_for

__all__ = ["FabricsAgent", "FabricsProblem", "FabricsStep", "FabricsUnavailable",
           "fabrics_forward_kinematics", "fabrics_python", "problem_for"]
