"""What an episode starts from and what an observation holds: plain data that the task base,
its hooks and the fabrics problems share (a leaf module: it imports no other task module)."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["Episode", "ObsParts"]


@dataclasses.dataclass(frozen=True)
class ObsParts:
    """An observation split into its parts: qpos (nq,), qvel (nv,), goal, scene."""

    qpos: np.ndarray
    qvel: np.ndarray
    goal: np.ndarray
    scene: np.ndarray


@dataclasses.dataclass(frozen=True)
class Episode:
    """How one episode of the world starts: qpos (nq,), qvel (nv,), goal (goal_dim,) and
    scene (scene_dim,)."""

    qpos: np.ndarray
    qvel: np.ndarray
    goal: np.ndarray
    scene: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
