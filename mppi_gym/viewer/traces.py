"""The rollouts of a plan as traces: the path of one tracked point over the horizon.

The tracked point is a ``framepos`` sensor of the task's model (the sensors a cost reads, so
every task has one): the one asked for, else the task's ``viewer_trace`` attribute where it
has one, else the model's first ``framepos`` sensor (PointNav: the robot, the Panda tasks: the
end effector). Each trace starts at the point's position in the observed state and follows
the rollout's T states, so a plan of K rollouts gives K polylines of T segments.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np

from mppi_gym.tasks.base import Task

__all__ = ["PlanTraces", "TraceSource", "framepos_sensors"]


def framepos_sensors(model: mujoco.MjModel) -> list[str]:
    """Names of the model's ``framepos`` sensors, in model order."""
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i) or f"sensor{i}"
            for i in range(model.nsensor)
            if int(model.sensor_type[i]) == int(mujoco.mjtSensor.mjSENS_FRAMEPOS)]


@dataclasses.dataclass(frozen=True)
class PlanTraces:
    """One plan's traces.

    Attributes:
        points: (K, T + 1, 3) each rollout's tracked point, from the observed state on.
        weights: (K,) the plan's importance weights (0 for a rollout with no finite cost).
        mean: (T + 1, 3) the weighted mean of the K paths (sum_k w_k points_k), or None when
            no rollout had a finite cost.
        best: index of the rollout with the lowest cost, or None (no finite cost).
    """

    points: np.ndarray
    weights: np.ndarray
    mean: np.ndarray | None
    best: int | None

    def segments(self) -> np.ndarray:
        """(K T, 2, 3) the K polylines as line segments, rollout by rollout."""
        p = self.points
        return np.stack([p[:, :-1], p[:, 1:]], axis=2).reshape(-1, 2, 3)

    def segment_colors(self, low: tuple[int, int, int] = (185, 185, 185),
                       high: tuple[int, int, int] = (30, 90, 230)) -> np.ndarray:
        """(K T, 2, 3) uint8: each rollout's colour from ``low`` (weight 0) to ``high``
        (the largest weight), so that the rollouts that shaped the plan stand out."""
        w = self.weights
        top = float(np.max(w)) if w.size and np.isfinite(w).all() and np.max(w) > 0 else 1.0
        a = np.sqrt(np.clip(np.nan_to_num(w) / top, 0.0, 1.0))[:, None]
        rgb = (1 - a) * np.asarray(low, float) + a * np.asarray(high, float)  # (K, 3)
        steps = self.points.shape[1] - 1
        return np.repeat(rgb, 2 * steps, axis=0).reshape(-1, 2, 3).astype(np.uint8)


def path_segments(path: np.ndarray) -> np.ndarray:
    """(N - 1, 2, 3) the segments of one polyline (N, 3)."""
    return np.stack([path[:-1], path[1:]], axis=1)


class TraceSource:
    """Reads the tracked point out of a plan's rollouts.

    Args:
        task: the planner's task (its model and sensor layout).
        sensor: a ``framepos`` sensor to track; None: ``task.viewer_trace`` if the task sets
            one, else the model's first ``framepos`` sensor.

    Raises:
        ValueError: ``sensor`` is not a ``framepos`` sensor of the model, or the model has
            none (the error lists those it has).
    """

    def __init__(self, task: Task, sensor: str | None = None) -> None:
        self.model = task.spec().compile()
        self.data = mujoco.MjData(self.model)
        choices = framepos_sensors(self.model)
        if sensor is None:
            sensor = getattr(task, "viewer_trace", None) or (choices[0] if choices else None)
        if sensor is None or sensor not in choices:
            raise ValueError(f"no framepos sensor {sensor!r} to trace in the model of "
                             f"{type(task).__name__}; its framepos sensors: "
                             f"{', '.join(choices) or 'none'}")
        self.sensor = sensor
        self.columns = task.layout.slice(sensor)

    def start(self, qpos: np.ndarray) -> np.ndarray:
        """(3,) the tracked point at ``qpos`` (nq,)."""
        self.data.qpos[:] = qpos
        mujoco.mj_fwdPosition(self.model, self.data)
        mujoco.mj_sensorPos(self.model, self.data)
        return np.array(self.data.sensordata[self.columns], dtype=float)

    def traces(self, qpos: np.ndarray, diagnostics: Any) -> PlanTraces:
        """The traces of a plan (:class:`~mppi_gym.agents.PlanDiagnostics`) made from the
        state ``qpos`` (nq,)."""
        path = np.asarray(diagnostics.rollouts.sensor(self.sensor), dtype=float)  # (K, T, 3)
        start = np.broadcast_to(self.start(qpos), (path.shape[0], 1, 3))
        points = np.concatenate([start, path], axis=1)
        points = np.where(np.isfinite(points), points, start[:, :1])  # a diverged rollout
        weights = np.asarray(diagnostics.weights, dtype=float)
        costs = np.asarray(diagnostics.costs, dtype=float)
        finite = np.isfinite(costs) & np.isfinite(weights)
        w = np.where(finite, weights, 0.0)
        if not finite.any() or w.sum() <= 0:
            return PlanTraces(points, w, None, None)
        mean = np.einsum("k,ktd->td", w / w.sum(), np.where(finite[:, None, None], points, 0))
        best = int(np.argmin(np.where(finite, costs, np.inf)))
        return PlanTraces(points, w, mean, best)
