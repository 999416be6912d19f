"""What a task tells the fabrics baseline (:mod:`mppi_gym.agents.fabrics`): robot kinematics,
collision bodies, goal and planner settings, as plain data (fabrics itself runs in its own
Python, see ``scripts/fabrics_env.sh``; nothing here imports it).

A task offers a problem through :meth:`Task.fabrics_problem`; the problems of the package's
tasks are built here (:func:`point_robot_problem` for PointNav, :func:`panda_problem` for
PandaReach), with the settings of fabrics 0.10.0's own examples (github maxspahn/fabrics,
``examples/``), each named where it is used. The paper (and ``shared/paper/EXPERIMENTS.md``)
names no fabrics settings; its runs came from localPlannerBench on an older fabrics API.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import mujoco
import numpy as np

from mppi_gym.robots.urdf_paths import find_package
from mppi_gym.tasks.episode import ObsParts

__all__ = ["FabricsProblem", "fabrics_goal", "panda_problem", "panda_urdf", "point_robot_problem"]

# fabrics (examples/point_robot_urdf.py of fabrics 0.10.0): the 3-DOF point robot, slides x, y
# and a hinge about z, as the task's MJCF (kinematics only).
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
# Its collision geometry and Finsler structure, quadratic attractor with identity metric,
# simply_damped forcing (examples/point_robot_urdf.py).
POINT_SETTINGS: Mapping[str, str] = {
    "collision_geometry": "-100/(1+ca.exp(3 * x - 1.5)) * xdot ** 2",
    "collision_finsler": "100/(1+ca.exp(3 * x - 1.5)) * (1 - ca.heaviside(xdot)) * xdot ** 2",
    "attractor_potential": "1.5 * ca.dot(x, ca.mtimes(np.identity(2), x))",
    "attractor_metric": "ca.SX(np.identity(x.size()[0]))",
    "forcing_type": "simply_damped",
    "damper_beta": "3.5",
}

# fabrics (examples/panda.py with panda_config.yaml of fabrics 0.10.0): the package defaults
# (speed-controlled forcing) with that file's limit and collision geometries, goal weight 1.
PANDA_SETTINGS: Mapping[str, str] = {
    "limit_geometry": "-1.0 / (x ** 1) * xdot ** 2",
    "limit_finsler": "1.0/(x**2) * (-0.5 * (ca.sign(xdot) - 1)) * xdot**2",
    "collision_geometry": "-0.2 / (x ** 1) * xdot ** 2",
    "collision_finsler": "0.2/(x**2) * (-0.5 * (ca.sign(xdot) - 1)) * xdot ** 2",
}
# panda_config.yaml, robot_representation.collision_links: spheres of 0.1 m on links 1-4, a
# capsule on link 5, a sphere of 0.15 m on link 7 (links 1 and 2 do not move; fabrics skips
# them). The example's second sub-goal (the hand's direction relative to link 7) is left out:
# PandaReach has no orientation goal.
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


@dataclasses.dataclass(frozen=True)
class FabricsProblem:
    """One task as fabrics sees it.

    Attributes:
        name: the task's name.
        source: the fabrics example its settings come from.
        dof: joints the planner controls (the first ``dof`` of qpos / qvel and of the controls).
        build: the server's build request (see ``mppi_gym/agents/fabrics/server.py``).
        links: URDF links whose origins the FK test compares with MuJoCo.
        obstacles: the observation's scene (scene_dim,) -> the obstacles as fabrics spheres
            (n, 4): centre x, y, z and radius.
    """

    name: str
    source: str
    dof: int
    build: Mapping[str, Any]
    links: tuple[str, ...]
    obstacles: Callable[[np.ndarray], np.ndarray]

    def request(self, parts: ObsParts) -> dict[str, Any]:
        """The act request for one observation's parts."""
        return {"op": "act", "q": parts.qpos[: self.dof].tolist(),
                "qdot": parts.qvel[: self.dof].tolist(), "goal": parts.goal.tolist(),
                "obstacles": np.asarray(self.obstacles(parts.scene)).tolist()}


def fabrics_goal(child: str, parent: str, dims: int, weight: float, epsilon: float
                 ) -> dict[str, Any]:
    """A fabrics goal definition: ``child`` link's position (its first ``dims`` coordinates)
    relative to ``parent``'s, with ``weight`` and tolerance ``epsilon`` [m]."""
    return {"subgoal0": {"weight": weight, "is_primary_goal": True, "indices": list(range(dims)),
                         "parent_link": parent, "child_link": child,
                         "desired_position": [0.0] * dims, "epsilon": epsilon,
                         "type": "staticSubGoal"}}


def panda_urdf() -> str:
    """example-robot-data's Panda URDF (``pip install -e ".[urdf]"``) as text."""
    try:
        root = find_package("example-robot-data")
    except FileNotFoundError as err:
        raise FileNotFoundError(
            "the fabrics PandaReach agent takes the Panda's kinematics from example-robot-data: "
            "pip install -e '.[urdf]'") from err
    return (root / "robots" / "panda_description" / "urdf" / "panda.urdf").read_text()


def point_robot_problem(planner: Mapping[str, str], num_obstacles: int, robot_radius: float,
                        goal_radius: float) -> FabricsProblem:
    """PointNav for fabrics, after ``examples/point_robot_urdf.py``: goal weight 0.25, one
    collision sphere (``robot_radius``) on the base, ``num_obstacles`` cylinders as circles in
    the plane (centre at z = 0, the robot's own height in its kinematics)."""
    weight = 0.25
    build = {
        "op": "build", "dof": 3, "urdf": POINT_URDF, "root_link": "world",
        "end_links": ["base_link"], "planner": {**POINT_SETTINGS, **planner},
        "construction": "components",
        "components": {"collision_links": ["base_link"], "number_obstacles": num_obstacles,
                       "goal": fabrics_goal("base_link", "world", 2, weight, goal_radius)},
        "fixed_args": {"radius_body_base_link": [robot_radius]}, "goal_weight": weight}

    def obstacles(scene: np.ndarray) -> np.ndarray:
        circles = np.asarray(scene).reshape(num_obstacles, 3)
        return np.column_stack([circles[:, :2], np.zeros(num_obstacles), circles[:, 2]])

    return FabricsProblem("PointNav", "examples/point_robot_urdf.py", 3, build, ("base_link",),
                          obstacles)


def panda_problem(planner: Mapping[str, str], model: mujoco.MjModel, num_obstacles: int,
                  goal_radius: float) -> FabricsProblem:
    """PandaReach for fabrics, after ``examples/panda.py`` with ``panda_config.yaml``: the
    joint limits of ``model`` (joints ``panda/joint1..7``), goal weight 1, the example's
    collision links, ``num_obstacles`` spheres (the world's)."""
    weight = 1.0
    ranges = np.array([model.joint(f"panda/joint{i}").range for i in range(1, 8)])
    problem = {
        "environment": {"number_spheres": {"static": num_obstacles, "dynamic": 0},
                        "number_planes": 0, "number_cuboids": {"static": 0, "dynamic": 0}},
        "goal": {"goal_definition": fabrics_goal(PANDA_EE_LINK, "panda_link0", 3, weight,
                                                 goal_radius)},
        "joint_limits": {"lower_limits": ranges[:, 0].tolist(),
                         "upper_limits": ranges[:, 1].tolist()},
        "robot_representation": {"collision_links": {k: dict(v) for k, v in
                                                     PANDA_COLLISION_LINKS.items()},
                                 "self_collision_pairs": {}},
    }
    build = {
        "op": "build", "dof": 7, "urdf": panda_urdf(), "root_link": "panda_link0",
        "end_links": [PANDA_EE_LINK], "planner": {**PANDA_SETTINGS, **planner},
        "construction": "problem", "problem": problem, "fixed_args": {}, "goal_weight": weight}
    links = tuple(f"panda_link{i}" for i in range(1, 9))
    return FabricsProblem("PandaReach", "examples/panda.py + panda_config.yaml", 7, build, links,
                          lambda scene: np.asarray(scene).reshape(num_obstacles, 4))
