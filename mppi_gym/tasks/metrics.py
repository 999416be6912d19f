"""Episode metrics shared by tasks (see :class:`~mppi_gym.tasks.base.EpisodeMetrics`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np

from mppi_gym.tasks.base import EpisodeMetrics

__all__ = ["ObstacleCourseMetrics"]


class ObstacleCourseMetrics(EpisodeMetrics):
    """Reach a goal without touching an obstacle: the paper's benchmark metrics.

    Reports after every step: ``is_success`` (within ``goal_radius`` of the goal and never in
    contact), ``goal_reached`` (ends the episode, contact or not), ``goal_distance`` [m],
    ``time`` [s], ``path_length`` [m] of the tracked point, ``min_clearance`` [m] (negative:
    penetration), ``contact_count`` (steps with any obstacle contact) and, once reached,
    ``time_to_goal`` [s].

    Args:
        data: the world's data at the start of the episode.
        goal: (n,) the goal of the tracked point.
        goal_radius: success distance [m].
        position: the tracked point (n,) of the world's data (the robot's xy, a site...).
        clearance: the smallest robot-obstacle distance [m] of the world's data.
        contact_sensors: MuJoCo ``contact`` sensors whose first reading (found) counts contact.
    """

    def __init__(
        self,
        data: mujoco.MjData,
        goal: np.ndarray,
        goal_radius: float,
        position: Callable[[mujoco.MjData], np.ndarray],
        clearance: Callable[[mujoco.MjData], float],
        contact_sensors: Sequence[str],
    ) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.goal_radius = float(goal_radius)
        self._position = position
        self._clearance = clearance
        self.contact_sensors = list(contact_sensors)
        self.path_length = 0.0
        self.contact_count = 0
        self.min_clearance = float(clearance(data))
        self.time_to_goal = math.nan
        self._last = np.array(position(data), dtype=float)

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, time: float) -> dict[str, Any]:
        point = np.array(self._position(data), dtype=float)
        self.path_length += float(np.linalg.norm(point - self._last))
        self._last = point
        self.min_clearance = min(self.min_clearance, float(self._clearance(data)))
        touching = any(data.sensor(name).data[0] > 0 for name in self.contact_sensors)
        self.contact_count += int(touching)
        distance = float(np.linalg.norm(point - self.goal))
        reached = distance < self.goal_radius
        if reached and math.isnan(self.time_to_goal):
            self.time_to_goal = time
        info: dict[str, Any] = {
            "is_success": bool(reached and self.contact_count == 0),
            "goal_reached": bool(reached),
            "goal_distance": distance,
            "time": time,
            "path_length": self.path_length,
            "min_clearance": self.min_clearance,
            "contact_count": self.contact_count,
        }
        if not math.isnan(self.time_to_goal):  # only once reached: no NaN placeholder in info
            info["time_to_goal"] = self.time_to_goal
        return info
