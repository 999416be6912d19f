"""What the mobile pushing tasks share: the scene, the paper's mobile push cost, the metrics.

## Description
The scene (MJCF written in code): a floor, fixed box obstacles (or walls) in the world body, a
free object (box or ball) named ``object``, a mocap goal marker and a robot of
:mod:`mppi_gym.robots.mobile` attached under ``robot/``. Its sensors are what the cost reads:
``robot_pos`` (the footprint's centre), ``object_pos`` and ``object_xaxis`` (the object's body
frame) and one ``contact_<obstacle>`` sensor per obstacle (found, force of its strongest
contact, any partner: robot or object). Each task (:mod:`~mppi_gym.tasks.omni_push_box`,
:mod:`~mppi_gym.tasks.omni_push_sphere`, :mod:`~mppi_gym.tasks.diff_drive_push_box`) gives its
obstacles, object, robot, start poses, goal and weights.

## Observation
qpos (the object's free joint 7, then the robot's joints), qvel (6 + the robot's), goal (3: x,
y, yaw).

## Action
The robot's velocity commands (its actuators; see each task).

## Cost (:class:`MobilePushWeights`: the paper's for the omnidirectional box)
The paper's for mobile pushing (eq. mobile_push) with three terms added::

    C = w_t ||p_R - p_O|| + w_Op ||p_G - p_O|| + w_Or |psi_O - psi_G|
        + w_a (cos(alpha) + 1) min(1, ||p_G - p_O|| / r_a) + w_c sum F_obst
        + w_cl sum_obst max(0, 1 - d_O / m) + w_clR sum_obst max(0, 1 - d_R / m)
        + w_g [object not within 0.9 x the success tolerance of position and yaw]

with alpha the angle between (p_R - p_O) and (p_G - p_O). A square box looks the same after a
quarter turn, so its yaw error is taken modulo pi/2 in the cost and the metrics alike. The
changes to the paper's cost (their runs: benchmarks/NOTES.md, "Task tuning history"):

- Within ``approach_radius`` (r_a) of the goal the alignment term fades, since the direction
  to the goal is undefined at the goal; ``approach_radius`` 0 is the paper's term.
- Clearance terms: d_O (d_R) is the gap between an obstacle and the circle around the object
  (the robot's footprint), m the task's ``clearance_margin``; they keep a margin where the
  contact-force term sees an obstacle only in rollouts that touch it. The robot's own term
  (w_clR) is separate because the circle around a square footprint overstates its reach by up
  to 0.1 m at the sides. Both weights are 0 where touching is allowed.
- The goal term w_g: a step cost that only rollouts ending the step inside the success
  tolerance escape (0.9 x position and yaw tolerance together, so that neither is traded for
  the other). 0 where the task has no such tolerance (``goal_region``).

## Reward for RL (``gym.make(id, reward="shaped")``)
:class:`~mppi_gym.tasks.rewards.PushReward` with :data:`MOBILE_PUSH_REWARD`: per step ``w (gamma
phi(s') - phi(s))`` with ``phi = -`` the robot's distance to the object in xy (w 2),
``cos(alpha) + 1`` of the alignment term (w 1), the object's distance to the goal [m] (w 10: a
push of about 1.8 m is worth about 18), its yaw error [rad] (w 2, modulo the symmetry; 0 for the
ball); ``+10`` once the task succeeds (which ends the episode, phi = 0), ``-1`` on each step
with an obstacle contact (where touching fails the episode; the ball's walls may be touched) and
``-0.01 mean((a / a_max)^2)``; ``gamma`` = 0.99 unless
``reward_weights=PushRewardWeights(gamma=...)`` sets the learner's. RL feature map:
``mobile_push`` (:meth:`MobilePushTask.rl_features`).

## Success (:class:`MobilePushMetrics`)
The object within the task's position (and yaw) tolerance of the goal or inside its
``goal_region``, slower than ``max_speed`` where the task sets one, and, where touching fails
the episode, no obstacle ever touched.

## Options (``gym.make(id, ...)``, :class:`MobilePushTask`)
``start`` (a key of the task's start poses: "A" or "B"), ``goal`` ((x, y, yaw); default the
task's, refused by a ValueError where the object cannot reach it); ``weights``, ``mppi``,
``randomization``, ``planner``.

## Version history
- v0 (of each task): the paper's mobile push cost with the three added terms above.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.engines.base import Trajectory
from mppi_gym.randomization import Randomization
from mppi_gym.robots import attach_robot
from mppi_gym.tasks.base import Episode, EpisodeMetrics, Task
from mppi_gym.tasks.costs import box_distance, contact_normal_force, wrap_angle
from mppi_gym.tasks.features import RLFeatures, mobile_push_features
from mppi_gym.tasks.mobile_scene import ARENA, Obstacle, scene_xml
from mppi_gym.tasks.rewards import (
    EpisodeReward,
    PushReward,
    PushRewardWeights,
    push_alignment,
)

Pose = tuple[float, float, float]  # x, y, yaw [m, m, rad]
GOAL_MARGIN = 0.9  # the goal term's share of the success tolerance (w_g)
# The shaped reward's weights (module docstring); the tool's height does not apply to a robot
# on the floor.
MOBILE_PUSH_REWARD = PushRewardWeights(approach=2.0, align=1.0, push=10.0, yaw=2.0, height=0.0,
                                       success=10.0, contact=1.0)


@dataclasses.dataclass(frozen=True)
class MobilePushWeights:
    """The paper's weights for the omnidirectional box push (figure non_prehensile_heijn_box)."""

    robot_to_object: float = 0.2  # w_t
    object_to_goal: float = 2.0  # w_Op
    object_yaw: float = 3.0  # w_Or
    push_align: float = 0.6  # w_a
    collision: float = 10.0  # w_c, per newton of obstacle contact force
    clearance: float = 0.0  # w_cl: object to obstacles, at zero gap (not the paper's term)
    robot_clearance: float = 0.0  # w_clR: robot to obstacles, at zero gap (not the paper's)
    outside_goal: float = 0.0  # w_g: per step outside the success tolerance (not the paper's)


def yaw_error(yaw: Any, goal_yaw: Any, symmetry: int) -> Any:
    """Yaw error wrapped to one symmetry sector: [-pi/n, pi/n) for an n-fold symmetric object
    (works on floats and jnp arrays); ``symmetry`` 0: round, no yaw error."""
    if symmetry == 0:
        return 0.0 * (yaw - goal_yaw)
    return wrap_angle(symmetry * (yaw - goal_yaw)) / symmetry


class MobilePushMetrics(EpisodeMetrics):
    """Object to the goal pose; obstacle contacts counted.

    Reports ``is_success``, ``goal_reached`` (ends the episode), ``position_error`` [m],
    ``yaw_error`` [rad] (modulo the object's symmetry), ``object_speed`` [m/s], ``time`` [s],
    ``contact_count`` (steps with any obstacle contact) and, once reached, ``time_to_success``
    [s]. Reached: within ``position_tol`` of the goal, or, where ``region`` (half extents
    (x, y) [m] of a rectangle centred on the goal) is given, inside that rectangle; within
    ``yaw_tol`` where given; and, where ``max_speed`` is given, slower than it. Success:
    reached, and (with ``no_contact``) no obstacle ever touched.
    """

    def __init__(self, goal: np.ndarray, obstacles: Sequence[Obstacle], symmetry: int,
                 position_tol: float, yaw_tol: float | None, max_speed: float | None,
                 no_contact: bool, region: tuple[float, float] | None = None) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.sensors = [f"contact_{ob.name}" for ob in obstacles]
        self.symmetry = symmetry
        self.position_tol, self.yaw_tol, self.max_speed = position_tol, yaw_tol, max_speed
        self.no_contact = no_contact
        self.region = region
        self.contact_count = 0
        self.time_to_success = math.nan

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, time: float) -> dict[str, Any]:
        body = data.body("object")
        xaxis = body.xmat.reshape(3, 3)[:, 0]
        distance = float(np.hypot(*(body.xpos[:2] - self.goal[:2])))
        dpsi = abs(float(yaw_error(math.atan2(xaxis[1], xaxis[0]), self.goal[2],
                                   self.symmetry)))
        speed = float(np.linalg.norm(body.cvel[3:5]))
        self.contact_count += int(any(data.sensor(s).data[0] > 0 for s in self.sensors))
        offset = np.abs(body.xpos[:2] - self.goal[:2])
        at_goal = (distance <= self.position_tol if self.region is None
                   else bool(offset[0] <= self.region[0] and offset[1] <= self.region[1]))
        reached = (at_goal
                   and (self.yaw_tol is None or dpsi <= self.yaw_tol)
                   and (self.max_speed is None or speed <= self.max_speed))
        success = reached and not (self.no_contact and self.contact_count)
        if reached and math.isnan(self.time_to_success):
            self.time_to_success = time
        info: dict[str, Any] = {
            "is_success": bool(success), "goal_reached": bool(reached),
            "position_error": distance, "yaw_error": dpsi, "object_speed": speed,
            "time": time, "contact_count": self.contact_count,
        }
        if not math.isnan(self.time_to_success):
            info["time_to_success"] = self.time_to_success
        return info


class MobilePushTask(Task):
    """A mobile robot pushes the ``object`` to a goal pose; subclasses set the scene.

    Class attributes: ``obstacles``; ``starts`` (start name -> (robot pose, object pose));
    ``default_goal``; ``obj`` (``"box"`` or ``"ball"``), ``obj_size``, ``obj_mass``,
    ``obj_friction``, ``obj_damping``; ``symmetry`` (yaw symmetry of the object, 0 round);
    ``position_tol``, ``goal_region``, ``yaw_tol``, ``max_speed`` and ``no_contact`` (see
    :class:`MobilePushMetrics`); ``robot`` (a builder of :mod:`mppi_gym.robots.mobile`).

    Args:
        start: a key of ``starts`` ("A" or "B").
        goal: (x, y, yaw) of the object's goal pose; None: ``default_goal``. A goal off the
            floor or where the object would overlap an obstacle raises a ValueError.
        **kwargs: ``weights``, ``mppi``, ``randomization``, ``planner`` (see :class:`Task`).
    """

    substeps = 2
    goal_dim = 3
    Weights: ClassVar[type] = MobilePushWeights
    randomize_world = True
    obstacles: ClassVar[tuple[Obstacle, ...]]
    starts: ClassVar[Mapping[str, tuple[Pose, Pose]]]
    default_goal: ClassVar[Pose]
    obj: ClassVar[str] = "box"
    obj_size: ClassVar[tuple[float, ...]] = (0.15, 0.15, 0.15)
    obj_mass: ClassVar[float] = 2.0
    obj_friction: ClassVar[float] = 0.5
    obj_damping: ClassVar[float] = 0.0
    symmetry: ClassVar[int] = 4
    position_tol: ClassVar[float] = 0.05
    goal_region: ClassVar[tuple[float, float] | None] = None
    yaw_tol: ClassVar[float | None] = 0.17
    max_speed: ClassVar[float | None] = None
    no_contact: ClassVar[bool] = True
    robot: ClassVar[Callable[[], mujoco.MjSpec]]
    robot_radius: ClassVar[float]  # of the circle around the robot's footprint [m]
    clearance_margin: ClassVar[float] = 0.1  # m of the clearance term [m]
    approach_radius: ClassVar[float] = 0.0  # r_a of the alignment term [m]; 0: the paper's
    # The paper's mobile randomization: object mass and friction +-30 %, size sigma 5 mm.
    default_randomization = Randomization(body_mass={"object": 0.3},
                                          geom_friction={"object": 0.3},
                                          geom_size={"object": 0.005})
    camera: ClassVar[Mapping[str, Any]] = {"distance": 5.5, "elevation": -60.0,
                                           "lookat": np.array([0.0, 0.0, 0.0])}
    jitter = (0.02, 0.05)  # start pose noise per episode: +-m in x and y, +-rad in yaw
    default_reward_weights: ClassVar[Any] = MOBILE_PUSH_REWARD
    feature_maps: ClassVar[tuple[str, ...]] = ("mobile_push",)

    def __init__(self, start: str = "A", goal: Sequence[float] | None = None,
                 **kwargs: Any) -> None:
        if start not in self.starts:
            raise ValueError(f"start must be one of {', '.join(map(repr, self.starts))}, got "
                             f"{start!r}")
        self.start = start
        self.goal = self.check_goal(self.default_goal if goal is None else goal)
        super().__init__(**kwargs)
        if self.goal_region is not None and self.weights.outside_goal:
            raise ValueError(f"{type(self).__name__}: weights.outside_goal must be 0: its "
                             "success is a goal_region, not a tolerance the goal term can use")

    def check_goal(self, goal: Any) -> np.ndarray:
        """``goal`` as a (3,) array; a ValueError says why a goal cannot be reached."""
        try:
            arr = np.asarray(goal, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"goal must be (x, y, yaw) numbers, got {goal!r}") from None
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"goal must be 3 finite numbers (x, y, yaw), got {goal!r}")
        reach = self.obj_size[0] * math.sqrt(2.0) if self.obj == "box" else self.obj_size[0]
        limit = ARENA - reach - 0.6  # room for the robot behind the object
        if max(abs(arr[0]), abs(arr[1])) > limit:
            raise ValueError(f"goal {arr[:2].tolist()} is unreachable: the object must end "
                             f"within |x|, |y| <= {limit:.2f} m of the floor's centre (the "
                             f"floor spans +-{ARENA} m)")
        for ob in self.obstacles:
            gap = np.abs(arr[:2] - ob.pos) - np.asarray(ob.half[:2])
            if np.all(gap < reach):
                raise ValueError(f"goal {arr[:2].tolist()} is unreachable: the object there "
                                 f"would overlap obstacle {ob.name!r} at {list(ob.pos)}")
        return arr

    def spec(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec.from_string(scene_xml(
            self.obstacles, self.obj, self.obj_size, self.obj_mass, self.obj_friction,
            self.obj_damping))
        attach_robot(spec, type(self).robot(), prefix="robot/")
        return spec

    def cost_terms(self, traj: Trajectory, controls: jax.Array,
                   goal: jax.Array) -> Mapping[str, jax.Array]:
        w = self.weights
        robot = traj.sensor("robot_pos")[..., :2]
        obj = traj.sensor("object_pos")[..., :2]
        xaxis = traj.sensor("object_xaxis")
        yaw = jnp.arctan2(xaxis[..., 1], xaxis[..., 0])
        robot_rel, goal_rel = robot - obj, goal[:2] - obj
        robot_dist = jnp.linalg.norm(robot_rel, axis=-1)
        goal_dist = jnp.linalg.norm(goal_rel, axis=-1)
        cos_alpha = jnp.sum(robot_rel * goal_rel, axis=-1) / (robot_dist * goal_dist + 1e-6)
        fade = (jnp.minimum(1.0, goal_dist / self.approach_radius) if self.approach_radius > 0
                else jnp.ones_like(goal_dist))
        force = contact_normal_force(traj, [f"contact_{ob.name}" for ob in self.obstacles])
        centres = jnp.asarray([ob.pos for ob in self.obstacles])
        halves = jnp.asarray([ob.half[:2] for ob in self.obstacles])
        obj_radius = (math.hypot(*self.obj_size[:2]) if self.obj == "box"
                      else self.obj_size[0])
        yaw_err = jnp.abs(yaw_error(yaw, goal[2], self.symmetry))
        # Within GOAL_MARGIN of the success tolerance (position and yaw together, so that one
        # is not traded for the other): a step cost that only rollouts reaching it escape.
        inside = goal_dist < GOAL_MARGIN * self.position_tol
        if self.yaw_tol is not None:
            inside = inside & (yaw_err < GOAL_MARGIN * self.yaw_tol)

        def intrusion(points: jax.Array, radius: float) -> jax.Array:
            gaps = box_distance(points, centres, halves) - radius
            return jnp.maximum(0.0, 1.0 - gaps / self.clearance_margin).sum(-1)

        return {
            "robot_to_object": w.robot_to_object * robot_dist,
            "object_to_goal": w.object_to_goal * goal_dist,
            "object_yaw": w.object_yaw * yaw_err,
            "push_align": w.push_align * (cos_alpha + 1.0) * fade,
            "collision": w.collision * force,
            "clearance": w.clearance * intrusion(obj, obj_radius),
            "robot_clearance": w.robot_clearance * intrusion(robot, self.robot_radius),
            "outside_goal": w.outside_goal * (1.0 - inside),
        }

    # ------------------------------------------------------------------ episodes

    def place_robot(self, model: mujoco.MjModel, qpos: np.ndarray, pose: Pose) -> None:
        """Write the robot's start ``pose`` into ``qpos`` (the robot's own joints)."""
        raise NotImplementedError

    def sample_episode(self, model: mujoco.MjModel, rng: np.random.Generator) -> Episode:
        robot_pose, obj_pose = self.starts[self.start]
        dxy, dyaw = self.jitter
        qpos = model.qpos0.copy()
        self.place_robot(model, qpos, (robot_pose[0] + rng.uniform(-dxy, dxy),
                                       robot_pose[1] + rng.uniform(-dxy, dxy),
                                       robot_pose[2] + rng.uniform(-dyaw, dyaw)))
        x = obj_pose[0] + rng.uniform(-dxy, dxy)
        y = obj_pose[1] + rng.uniform(-dxy, dxy)
        yaw = obj_pose[2] + rng.uniform(-dyaw, dyaw)
        size = model.geom("object").size  # the world's (possibly randomized) object
        adr = model.joint("object").qposadr[0]
        qpos[adr:adr + 3] = (x, y, size[2] if self.obj == "box" else size[0])
        qpos[adr + 3:adr + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        return Episode(qpos, np.zeros(self.nv), self.goal.copy())

    def show_goal(self, model: mujoco.MjModel, data: mujoco.MjData, goal: np.ndarray) -> None:
        x, y, yaw = goal
        data.mocap_pos[0] = (x, y, 0.0)
        data.mocap_quat[0] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))

    def episode_metrics(self, model: mujoco.MjModel, data: mujoco.MjData,
                        episode: Episode) -> EpisodeMetrics:
        return MobilePushMetrics(episode.goal, self.obstacles, self.symmetry, self.position_tol,
                                 self.yaw_tol, self.max_speed, self.no_contact,
                                 self.goal_region)

    # ------------------------------------------------------------------ rewards for RL

    def push_distances(self, data: mujoco.MjData, goal: np.ndarray) -> dict[str, float]:
        """The shaped reward's distances at ``data`` (see the module docstring): approach
        [m], align (cos(alpha) + 1), push [m], yaw [rad] and height (0: not used)."""
        robot = data.sensor("robot_pos").data[:2]
        body = data.body("object")
        xaxis = body.xmat.reshape(3, 3)[:, 0]
        robot_rel, goal_rel = robot - body.xpos[:2], goal[:2] - body.xpos[:2]
        yaw = math.atan2(float(xaxis[1]), float(xaxis[0]))
        return {"approach": float(np.linalg.norm(robot_rel)),
                "align": push_alignment(robot_rel, goal_rel),
                "push": float(np.linalg.norm(goal_rel)),
                "yaw": abs(float(yaw_error(yaw, float(goal[2]), self.symmetry))),
                "height": 0.0}

    def shaped_reward(self, model: mujoco.MjModel, data: mujoco.MjData, episode: Episode,
                      weights: PushRewardWeights) -> EpisodeReward:
        """The shaped reward of the module docstring."""
        goal = np.asarray(episode.goal, dtype=float)
        scale = np.maximum(np.abs(self.ctrl_low), np.abs(self.ctrl_high))
        return PushReward(weights, lambda d: self.push_distances(d, goal), data, scale)


    def rl_features(self, name: str) -> RLFeatures:
        """``mobile_push`` (14 + 4 n,): the object, the goal and the obstacles in the robot's
        frame (:func:`~mppi_gym.tasks.features.mobile_push_features`)."""
        if name not in self.feature_maps:
            return super().rl_features(name)
        return mobile_push_features(self)


def place_planar(model: mujoco.MjModel, qpos: np.ndarray, pose: Pose) -> None:
    """The omnidirectional base's start pose: its joints x, y, yaw."""
    for name, value in zip(("x", "y", "yaw"), pose, strict=True):
        qpos[model.joint(f"robot/{name}").qposadr[0]] = value


def place_free(model: mujoco.MjModel, qpos: np.ndarray, pose: Pose) -> None:
    """The differential-drive robot's start pose: its free joint (height from qpos0)."""
    adr = model.joint("robot/chassis").qposadr[0]
    qpos[adr:adr + 2] = pose[:2]
    qpos[adr + 3:adr + 7] = (math.cos(pose[2] / 2), 0.0, 0.0, math.sin(pose[2] / 2))
