"""What fabrics is told about each task: robot kinematics, collision bodies, goal, settings.

The paper (and ``shared/paper/EXPERIMENTS.md``) names no fabrics settings; its runs came from
localPlannerBench on an older fabrics API. The settings here are those of fabrics 0.10.0's own
examples (github maxspahn/fabrics, ``examples/``), each named where it is used:

- PointNav: ``examples/point_robot_urdf.py``, the 3-DOF (x, y, yaw) point robot: its collision
  geometry and Finsler structure, quadratic attractor with identity metric, ``simply_damped``
  forcing with ``damper_beta = 3.5``, goal weight 0.25, one collision sphere on the base.
- PandaReach: ``examples/panda.py`` with ``panda_config.yaml``: the package defaults
  (speed-controlled forcing) with that file's limit and collision geometries, goal weight 1,
  and its collision bodies (spheres of 0.1 m on links 1-4, a capsule on link 5, a sphere of
  0.15 m on link 7; links 1 and 2 do not move and fabrics skips them). The example's second
  sub-goal (the hand's direction relative to link 7) is left out: PandaReach has no orientation
  goal.

Each task's obstacles are spheres for fabrics: PointNav's cylinders are circles in the plane
(centre at z = 0, the robot's own height in its FK), PandaReach's spheres are the world's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from mppi_gym.robots.urdf_paths import find_package
from mppi_gym.tasks.base import ObsParts, Task
from mppi_gym.tasks.panda_reach import NUM_OBSTACLES as REACH_OBSTACLES
from mppi_gym.tasks.panda_reach import PandaReachTask
from mppi_gym.tasks.point_nav import NUM_OBSTACLES as NAV_OBSTACLES
from mppi_gym.tasks.point_nav import ROBOT_RADIUS, PointNavTask

__all__ = ["PLANNER_FIELDS", "FabricsProblem", "panda_urdf", "problem_for"]

# ParameterizedFabricPlanner's keyword arguments in fabrics 0.10.0 (FabricPlannerConfig).
PLANNER_FIELDS = ("forcing_type", "base_energy", "collision_geometry", "collision_finsler",
                  "limit_geometry", "limit_finsler", "self_collision_geometry",
                  "self_collision_finsler", "geometry_plane_constraint",
                  "finsler_plane_constraint", "attractor_potential", "attractor_metric",
                  "damper_beta", "damper_eta")

# The 3-DOF point robot: slides x, y and a hinge about z, as the task's MJCF (kinematics only).
POINT_URDF = """<?xml version="1.0"?>
<robot name="point_nav">
  <link name="world"/><link name="base_x"/><link name="base_y"/><link name="base_link"/>
  <joint name="x" type="prismatic"><parent link="world"/><child link="base_x"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="100" velocity="1.5"/></joint>
  <joint name="y" type="prismatic"><parent link="base_x"/><child link="base_y"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-100" upper="100" effort="100" velocity="1.5"/></joint>
  <joint name="yaw" type="revolute"><parent link="base_y"/><child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-100" upper="100" effort="100" velocity="1.5"/></joint>
</robot>
"""

# examples/point_robot_urdf.py
POINT_SETTINGS: Mapping[str, str] = {
    "collision_geometry": "-100/(1+ca.exp(3 * x - 1.5)) * xdot ** 2",
    "collision_finsler": "100/(1+ca.exp(3 * x - 1.5)) * (1 - ca.heaviside(xdot)) * xdot ** 2",
    "attractor_potential": "1.5 * ca.dot(x, ca.mtimes(np.identity(2), x))",
    "attractor_metric": "ca.SX(np.identity(x.size()[0]))",
    "forcing_type": "simply_damped",
    "damper_beta": "3.5",
}
# examples/panda_config.yaml, section fabrics (the rest: FabricPlannerConfig's defaults)
PANDA_SETTINGS: Mapping[str, str] = {
    "limit_geometry": "-1.0 / (x ** 1) * xdot ** 2",
    "limit_finsler": "1.0/(x**2) * (-0.5 * (ca.sign(xdot) - 1)) * xdot**2",
    "collision_geometry": "-0.2 / (x ** 1) * xdot ** 2",
    "collision_finsler": "0.2/(x**2) * (-0.5 * (ca.sign(xdot) - 1)) * xdot ** 2",
}
# examples/panda_config.yaml, robot_representation.collision_links
PANDA_COLLISION_LINKS: Mapping[str, Mapping[str, Mapping[str, float]]] = {
    "panda_link1": {"sphere": {"radius": 0.1}},
    "panda_link2": {"sphere": {"radius": 0.1}},
    "panda_link3": {"sphere": {"radius": 0.1}},
    "panda_link4": {"sphere": {"radius": 0.1}},
    "panda_link5": {"capsule": {"radius": 0.01, "length": 0.05}},
    "panda_link7": {"sphere": {"radius": 0.15}},
}
# The task's `ee` site (the bare flange) is URDF link panda_link8: link7 + 0.107 m along z.
PANDA_EE_LINK = "panda_link8"


def panda_urdf() -> str:
    """example-robot-data's Panda URDF (``pip install -e ".[urdf]"``) as text."""
    try:
        root = find_package("example-robot-data")
    except FileNotFoundError as err:
        raise FileNotFoundError(
            "the fabrics PandaReach agent takes the Panda's kinematics from example-robot-data: "
            "pip install -e '.[urdf]'") from err
    return (root / "robots" / "panda_description" / "urdf" / "panda.urdf").read_text()


@dataclasses.dataclass(frozen=True)
class FabricsProblem:
    """One task as fabrics sees it.

    Attributes:
        name: the task's name.
        source: the fabrics example its settings come from.
        dof: joints the planner controls (the first ``dof`` of qpos / qvel and of the controls).
        build: the server's build request (see ``server.py``).
        links: URDF links whose origins the FK test compares with MuJoCo.
    """

    name: str
    source: str
    dof: int
    build: Mapping[str, Any]
    links: tuple[str, ...]

    def request(self, parts: ObsParts) -> dict[str, Any]:
        """The act request for one observation's parts."""
        if self.name == "PointNav":
            scene = parts.scene.reshape(NAV_OBSTACLES, 3)
            obstacles = np.column_stack([scene[:, :2], np.zeros(NAV_OBSTACLES), scene[:, 2]])
        else:
            obstacles = parts.scene.reshape(REACH_OBSTACLES, 4)
        return {"op": "act", "q": parts.qpos[: self.dof].tolist(),
                "qdot": parts.qvel[: self.dof].tolist(), "goal": parts.goal.tolist(),
                "obstacles": obstacles.tolist()}


def _goal(child: str, parent: str, dims: int, weight: float, epsilon: float) -> dict[str, Any]:
    return {"subgoal0": {"weight": weight, "is_primary_goal": True, "indices": list(range(dims)),
                         "parent_link": parent, "child_link": child,
                         "desired_position": [0.0] * dims, "epsilon": epsilon,
                         "type": "staticSubGoal"}}


def problem_for(task: Task, planner: Mapping[str, str] | None = None) -> FabricsProblem:
    """The fabrics problem of ``task`` (PointNav or PandaReach), with ``planner`` expressions
    over the example's (``ParameterizedFabricPlanner`` keyword arguments, :data:`PLANNER_FIELDS`).
    """
    unknown = sorted(set(planner or {}) - set(PLANNER_FIELDS))
    if unknown:
        raise ValueError(f"unknown fabrics planner settings {unknown}; valid: "
                         f"{', '.join(PLANNER_FIELDS)}")
    if isinstance(task, PointNavTask):
        weight = 0.25
        build = {
            "op": "build", "dof": 3, "urdf": POINT_URDF, "root_link": "world",
            "end_links": ["base_link"], "planner": {**POINT_SETTINGS, **(planner or {})},
            "construction": "components",
            "components": {"collision_links": ["base_link"], "number_obstacles": NAV_OBSTACLES,
                           "goal": _goal("base_link", "world", 2, weight, task.goal_radius)},
            "fixed_args": {"radius_body_base_link": [ROBOT_RADIUS]}, "goal_weight": weight}
        return FabricsProblem("PointNav", "examples/point_robot_urdf.py", 3, build,
                              ("base_link",))
    if isinstance(task, PandaReachTask):
        weight = 1.0
        model = task.spec().compile()
        ranges = np.array([model.joint(f"panda/joint{i}").range for i in range(1, 8)])
        problem = {
            "environment": {"number_spheres": {"static": REACH_OBSTACLES, "dynamic": 0},
                            "number_planes": 0, "number_cuboids": {"static": 0, "dynamic": 0}},
            "goal": {"goal_definition": _goal(PANDA_EE_LINK, "panda_link0", 3, weight,
                                              task.goal_radius)},
            "joint_limits": {"lower_limits": ranges[:, 0].tolist(),
                             "upper_limits": ranges[:, 1].tolist()},
            "robot_representation": {"collision_links": {k: dict(v) for k, v in
                                                         PANDA_COLLISION_LINKS.items()},
                                     "self_collision_pairs": {}},
        }
        build = {
            "op": "build", "dof": 7, "urdf": panda_urdf(), "root_link": "panda_link0",
            "end_links": [PANDA_EE_LINK], "planner": {**PANDA_SETTINGS, **(planner or {})},
            "construction": "problem", "problem": problem, "fixed_args": {},
            "goal_weight": weight}
        links = tuple(f"panda_link{i}" for i in range(1, 9))
        return FabricsProblem("PandaReach", "examples/panda.py + panda_config.yaml", 7, build,
                              links)
    raise TypeError(f"no fabrics problem for task {type(task).__name__}: the fabrics baseline "
                    "covers PointNav and PandaReach (the paper's motion-planning benchmarks)")
