"""What fabrics is told about each task: the task's own :meth:`Task.fabrics_problem` (robot
kinematics, collision bodies, goal, settings; :class:`~mppi_gym.tasks.fabrics.FabricsProblem`),
with the caller's planner settings checked by name first.

The settings come from fabrics 0.10.0's own examples (github maxspahn/fabrics, ``examples/``),
each named in the task module that uses it; the paper (and ``shared/paper/EXPERIMENTS.md``)
names none.
"""

from __future__ import annotations

from collections.abc import Mapping

from mppi_gym.tasks.base import Task
from mppi_gym.tasks.fabrics import FabricsProblem, panda_urdf

__all__ = ["PLANNER_FIELDS", "FabricsProblem", "panda_urdf", "problem_for"]

# ParameterizedFabricPlanner's keyword arguments in fabrics 0.10.0 (FabricPlannerConfig).
PLANNER_FIELDS = ("forcing_type", "base_energy", "collision_geometry", "collision_finsler",
                  "limit_geometry", "limit_finsler", "self_collision_geometry",
                  "self_collision_finsler", "geometry_plane_constraint",
                  "finsler_plane_constraint", "attractor_potential", "attractor_metric",
                  "damper_beta", "damper_eta")


def problem_for(task: Task, planner: Mapping[str, str] | None = None) -> FabricsProblem:
    """The fabrics problem of ``task`` (:meth:`Task.fabrics_problem`; NotImplementedError
    naming the task where it has none), with ``planner`` expressions over the task's
    (``ParameterizedFabricPlanner`` keyword arguments, :data:`PLANNER_FIELDS`)."""
    unknown = sorted(set(planner or {}) - set(PLANNER_FIELDS))
    if unknown:
        raise ValueError(f"unknown fabrics planner settings {unknown}; valid: "
                         f"{', '.join(PLANNER_FIELDS)}")
    return task.fabrics_problem(dict(planner or {}))
