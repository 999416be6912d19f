"""What ``mppi-gym eval`` records per step, through the evaluation loop's recorder hook.

:class:`TraceRecorder` is a :class:`mppi_gym.evaluation.StepRecorder`: for every episode it
keeps an :class:`EpisodeTrace` with

- the path of every ``framepos`` sensor of the task's model (the robot's ``robot_pos`` or
  ``ee_pos``, the object's ``object_pos``): nothing is named per task;
- the scene seen from above at the reset: the geoms the task watches with ``contact`` sensors
  (its obstacles, which its collision cost reads) and the other collidable geoms fixed to the
  world, as footprints; and the goal marker (the model's ``goal`` site or body);
- every cost term of ``info`` (``cost_<name>``) after every step;
- the planner's diagnostics after every step where the agent has them (``agent.last``: eta,
  beta, effective sample size, min cost);
- the control effort of every step: ``mean((a / a_max)^2)`` over the controls of the action as
  the world applies it (clipped to its box; ``a_max`` the larger bound in magnitude), 0 for no
  command and 1 for every control at its limit, so agents compare whatever their action scale;

and it streams rendered frames of the first episodes to a video writer.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

__all__ = ["DIAGNOSTICS", "EpisodeTrace", "Footprint", "TraceRecorder", "control_effort",
           "scene_footprints"]

# The fields of ``agent.last`` (MPPI's PlanDiagnostics) recorded after every step.
DIAGNOSTICS = ("eta", "beta", "ess", "min_cost")


def control_effort(space: Any, action: np.ndarray) -> float:
    """``mean((a / a_max)^2)`` of ``action`` clipped to the Box ``space``; ``a_max`` per control
    is max(|low|, |high|) (an unbounded or zero bound counts as 1)."""
    low, high = np.asarray(space.low, dtype=float), np.asarray(space.high, dtype=float)
    scale = np.maximum(np.abs(low), np.abs(high))
    scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
    a = np.clip(np.asarray(action, dtype=float).reshape(low.shape), low, high)
    return float(np.mean((a / scale) ** 2))


@dataclasses.dataclass(frozen=True)
class Footprint:
    """A geom seen from above: a circle (``xy`` (2,) centre, ``radius``) or a polygon (``xy``
    (n, 2) corners in order, ``radius`` 0); ``role`` is ``"obstacle"`` or ``"scene"``."""

    name: str
    role: str
    kind: str
    xy: np.ndarray
    radius: float = 0.0


@dataclasses.dataclass
class EpisodeTrace:
    """One episode, step by step.

    Attributes:
        seed: the episode's seed.
        dt: seconds per control step.
        positions: sensor name -> (steps + 1, 3) positions, the reset's first.
        costs: term name -> (steps,) values after each step.
        diagnostics: name -> (steps,) values after each step (empty for agents without them).
        effort: (steps,) control effort of each step (see the module's docstring).
        scene: the footprints at the reset.
        goal: (3,) the goal marker's position, or None.
        video: where its video went, or None.
    """

    seed: int
    dt: float
    positions: dict[str, list[np.ndarray]] = dataclasses.field(default_factory=dict)
    costs: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    diagnostics: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    effort: list[float] = dataclasses.field(default_factory=list)
    scene: list[Footprint] = dataclasses.field(default_factory=list)
    goal: np.ndarray | None = None
    video: Any = None

    def path(self, name: str) -> np.ndarray:
        """(steps + 1, 3) positions of sensor ``name``."""
        return np.asarray(self.positions[name], dtype=float).reshape(-1, 3)


def _hull(points: np.ndarray) -> np.ndarray:
    """(m, 2) convex hull, counter-clockwise (Andrew's monotone chain) of (n, 2) points."""
    pts = sorted({(float(x), float(y)) for x, y in np.round(points, 9)})
    if len(pts) <= 2:
        return np.asarray(pts)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.asarray(lower[:-1] + upper[:-1])


def _footprint(model: mujoco.MjModel, data: mujoco.MjData, g: int, role: str) -> Footprint:
    """Geom ``g`` from above: round shapes standing upright as circles, the rest as the hull of
    their bounding box's corners (MuJoCo's ``geom_aabb``, in the geom's frame)."""
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
    kind, size = int(model.geom_type[g]), model.geom_size[g]
    pos, mat = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
    upright = abs(mat[2, 2]) > 0.99
    if kind == int(mujoco.mjtGeom.mjGEOM_SPHERE) or (upright and kind in (
            int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_CAPSULE))):
        return Footprint(name, role, "circle", pos[:2].copy(), float(size[0]))
    centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    world = pos + (centre + corners * half) @ mat.T
    return Footprint(name, role, "polygon", _hull(world[:, :2]))


def scene_footprints(model: mujoco.MjModel, data: mujoco.MjData) -> list[Footprint]:
    """The scene from above: obstacles (the geom1 of every ``contact`` sensor) and the other
    collidable geoms fixed to the world (no planes or height fields)."""
    obstacles = {int(model.sensor_objid[i]) for i in range(model.nsensor)
                 if int(model.sensor_type[i]) == int(mujoco.mjtSensor.mjSENS_CONTACT)
                 and int(model.sensor_objtype[i]) == int(mujoco.mjtObj.mjOBJ_GEOM)}
    out = [_footprint(model, data, g, "obstacle") for g in sorted(obstacles)]
    flat = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD))
    for g in range(model.ngeom):
        static = int(model.body_weldid[model.geom_bodyid[g]]) == 0
        collides = model.geom_contype[g] or model.geom_conaffinity[g]
        if g not in obstacles and static and collides and int(model.geom_type[g]) not in flat:
            out.append(_footprint(model, data, g, "scene"))
    return out


def goal_marker(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray | None:
    """(3,) where the task's goal marker is (a site or a body named ``goal``), or None."""
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "goal")
    if site >= 0:
        return data.site_xpos[site].copy()
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "goal")
    return data.xpos[body].copy() if body >= 0 else None


def _frame_sensors(model: mujoco.MjModel) -> dict[str, int]:
    """name -> sensordata address of every ``framepos`` sensor."""
    return {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i) or f"sensor{i}":
            int(model.sensor_adr[i]) for i in range(model.nsensor)
            if int(model.sensor_type[i]) == int(mujoco.mjtSensor.mjSENS_FRAMEPOS)}


class TraceRecorder:
    """Records an :class:`EpisodeTrace` per episode (see the module's docstring).

    Args:
        video_episodes: render the first this many episodes (the world's ``render()`` must give
            rgb arrays) into ``open_video(seed)``'s writer: a frame at the reset and after every
            step, so steps + 1 frames.
        open_video: ``seed -> writer`` with ``append(frame (H, W, 3) uint8)`` and ``close() ->
            path``.
        render: ``env -> frame`` (default ``env.render()``).
    """

    def __init__(self, video_episodes: int = 0,
                 open_video: Callable[[int], Any] | None = None,
                 render: Callable[[Any], np.ndarray] | None = None) -> None:
        if video_episodes and open_video is None:
            raise ValueError("video_episodes needs open_video")
        self.video_episodes = video_episodes
        self.open_video = open_video
        self.render: Callable[[Any], np.ndarray] = render or (lambda env: env.render())
        self.traces: list[EpisodeTrace] = []
        self._sensors: dict[str, int] = {}
        self._writer: Any = None

    @property
    def current(self) -> EpisodeTrace:
        return self.traces[-1]

    def _positions(self, data: mujoco.MjData) -> None:
        for name, adr in self._sensors.items():
            self.current.positions[name].append(data.sensordata[adr:adr + 3].copy())

    def on_reset(self, env: Any, obs: np.ndarray, info: dict[str, Any], seed: int) -> None:
        world = env.unwrapped
        model, data = world.model, world.data
        self._sensors = _frame_sensors(model)
        trace = EpisodeTrace(seed, float(getattr(world, "dt", model.opt.timestep)),
                             positions={name: [] for name in self._sensors},
                             scene=scene_footprints(model, data), goal=goal_marker(model, data))
        self.traces.append(trace)
        self._positions(data)
        if len(self.traces) <= self.video_episodes:
            assert self.open_video is not None
            self._writer = self.open_video(seed)
            self._writer.append(self.render(env))

    def on_step(self, env: Any, policy: Any, action: np.ndarray, obs: np.ndarray,
                reward: float, info: dict[str, Any]) -> None:
        trace = self.current
        self._positions(env.unwrapped.data)
        trace.effort.append(control_effort(env.action_space, action))
        for key, value in info.items():
            if key.startswith("cost_"):
                trace.costs.setdefault(key[len("cost_"):], []).append(float(value))
        last = getattr(policy, "last", None)
        if last is not None:
            for name in DIAGNOSTICS:
                if hasattr(last, name):
                    trace.diagnostics.setdefault(name, []).append(float(getattr(last, name)))
        if self._writer is not None:
            self._writer.append(self.render(env))

    def on_end(self, result: Any) -> None:
        self.close_video()

    def close_video(self) -> None:
        """Finish the video being written (at an episode's end, or when a run stops)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            self.current.video = writer.close()
