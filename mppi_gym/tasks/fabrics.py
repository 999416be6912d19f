"""What a task tells the fabrics baseline (:mod:`mppi_gym.agents.fabrics`): robot kinematics,
collision bodies, goal and planner settings, as plain data (fabrics itself runs in its own
Python, see ``scripts/fabrics_env.sh``; nothing here imports it).

A task offers a problem through :meth:`Task.fabrics_problem`; its settings are those of
fabrics 0.10.0's own examples (github maxspahn/fabrics, ``examples/``), named in the task
module. The paper (and ``shared/paper/EXPERIMENTS.md``) names no fabrics settings; its runs came
from localPlannerBench on an older fabrics API.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from mppi_gym.robots.urdf_paths import find_package
from mppi_gym.tasks.base import ObsParts

__all__ = ["FabricsProblem", "fabrics_goal", "panda_urdf"]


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
