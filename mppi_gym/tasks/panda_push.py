"""PandaPush: a Panda with a stick pushes a square block to Pose 1 (0 deg) or Pose 2 (90 deg).

## Description
The paper's experiment 4 (after Arruda et al. 2017): the block (10 x 10 x 5 cm, 0.5 kg, on a table)
starts at (0.45, -0.10) in the robot's base frame; Pose 1 is (0.45, 0.15, 0 deg), Pose 2
(0.55, 0.12, 90 deg). Block mass and friction are randomized +-30 % in every rollout, and the
world's block is drawn from the same ranges at every reset.

## Observation (30,)
qpos (14: block free joint 7 + arm 7), qvel (13: 6 + 7), goal (3: x, y, yaw).

## Action (7,)
Joint-velocity commands of the 7 arm joints [rad/s] (joints 1-4 in [-2.175, 2.175], 5-7 in
[-2.61, 2.61]); dt = 0.04 s (two 0.02 s physics steps).

## Cost (:class:`PushWeights`, the paper's)
::

    C_dist       = w_t ||p_R - p_O|| + w_Op ||p_G - p_O|| + w_Or |psi_O - psi_G|
    C_push_align = w_a (cos(alpha) + 1),  alpha = angle between (p_R - p_O) and (p_G - p_O)
    C_ee_align   = w_eer ||[roll, pitch]|| + w_eeh |z_R - d_h|

with p_R the stick tip, p_O / psi_O the block's position / yaw and p_G / psi_G the goal's;
w_t 1, w_Op 16, w_Or 2, w_a 0.8, w_eer 0.5, w_eeh 8, d_h 0.025 m. MPPI: K = 192, T = 8.

## Reward for RL (``gym.make(id, reward="shaped")``, :class:`~mppi_gym.tasks.rewards.PushReward`)
Per step and per stage ``w (gamma phi(s') - phi(s))`` with ``phi = -`` the stick tip's
distance to the block's centre (w 5), ``cos(alpha) + 1`` of the planner's alignment term (w 1),
the block's distance to the goal [m] (w 20: a whole push is about 0.25 m, so about 5), its yaw
error [rad] (w 1) and the tip's height error against the block's mid-height (w 5); ``+10`` once
the push succeeds (which ends the episode, phi = 0), ``-0.01 mean((qdot_cmd / qdot_max)^2)``;
``gamma`` = 0.99 unless ``reward_weights=PushRewardWeights(gamma=...)`` sets the learner's. RL
feature map: ``push`` (:meth:`PandaPushTask.rl_features`).

## Success
The block settled (slower than 0.02 m/s) with the paper's metric ``1.5 (|dx| + |dy|) + 0.01
|dpsi|`` (metres, radians) at or below ``success_cost``; success ends the episode (250 control
steps at most).

## Options (``gym.make(id, ...)``, :class:`PandaPushTask`)
``goal_pose`` (1 or 2; default 1), ``success_cost`` (0.02); ``weights``, ``mppi``,
``randomization``, ``planner``.

## Version history
- v0: the paper's experiment in MuJoCo.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.engines.base import Trajectory
from mppi_gym.randomization import Randomization
from mppi_gym.robots import PANDA_HOME, PANDA_JOINTS, attach_robot, panda_spec
from mppi_gym.settings import MjxSettings, MPPIConfig, PlannerSettings, WarpSettings
from mppi_gym.tasks.base import Episode, EpisodeMetrics, Task, asset_path
from mppi_gym.tasks.checks import positive
from mppi_gym.tasks.costs import wrap_angle
from mppi_gym.tasks.features import RLFeatures, split
from mppi_gym.tasks.rewards import (
    EpisodeReward,
    PushReward,
    PushRewardWeights,
    push_alignment,
)

# Goal poses (x, y, yaw) on the table, in the robot's base frame [m, m, rad].
POSES: dict[int, tuple[float, float, float]] = {1: (0.45, 0.15, 0.0), 2: (0.55, 0.12, np.pi / 2)}
OBJECT_START = (0.45, -0.10, 0.0)
OBJECT_HALF_HEIGHT = 0.025
# The object counts as at rest below this linear speed [m/s].
SETTLED_SPEED = 0.02


def push_metric(dx: float, dy: float, dpsi: float) -> float:
    """The paper's final cost 1.5 (|dx| + |dy|) + 0.01 |dpsi| (metres, radians)."""
    return 1.5 * (abs(dx) + abs(dy)) + 0.01 * abs(dpsi)


@dataclasses.dataclass(frozen=True)
class PushWeights:
    """The paper's weights for the Panda stick push (footnote of section IV-C)."""

    robot_to_object: float = 1.0  # w_t
    object_to_goal: float = 16.0  # w_Op
    object_yaw: float = 2.0  # w_Or
    ee_height: float = 8.0  # w_eeh
    ee_tilt: float = 0.5  # w_eer
    push_align: float = 0.8  # w_a
    ee_height_target: float = 0.025  # d_h: stick tip at the block's mid-height [m]


def push_cost_terms(
    traj: Trajectory, goal: jax.Array, w: Any, ee_sensor: str = "ee_pos"
) -> dict[str, jax.Array]:
    """The paper's push cost terms (K, T), shared by every pushing task."""
    tip = traj.sensor(ee_sensor)
    obj = traj.sensor("object_pos")
    xaxis = traj.sensor("object_xaxis")
    yaw = jnp.arctan2(xaxis[..., 1], xaxis[..., 0])
    robot_rel = tip[..., :2] - obj[..., :2]
    goal_rel = goal[:2] - obj[..., :2]
    robot_dist = jnp.linalg.norm(robot_rel, axis=-1)
    goal_dist = jnp.linalg.norm(goal_rel, axis=-1)
    cos_alpha = jnp.sum(robot_rel * goal_rel, axis=-1) / (robot_dist * goal_dist + 1e-6)
    return {
        "robot_to_object": w.robot_to_object * robot_dist,
        "object_to_goal": w.object_to_goal * goal_dist,
        "object_yaw": w.object_yaw * jnp.abs(wrap_angle(yaw - goal[2])),
        "push_align": w.push_align * (cos_alpha + 1.0),
    }


class PushMetrics(EpisodeMetrics):
    """A push is complete once the object has settled in place (the task's ``is_done``).

    Reports ``is_success``, the paper's ``final_cost``, ``position_error`` [m],
    ``yaw_error`` [rad], ``time`` [s] and, once complete, ``completion_time`` [s].
    """

    def __init__(self, task: PandaPushTask, goal: np.ndarray) -> None:
        self.task = task
        self.goal = np.asarray(goal, dtype=float)
        self.completion_time = float("nan")

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, time: float) -> dict[str, Any]:
        body = data.body("object")
        xaxis = body.xmat.reshape(3, 3)[:, 0]
        dx, dy = body.xpos[0] - self.goal[0], body.xpos[1] - self.goal[1]
        dpsi = self.task.yaw_error(float(np.arctan2(xaxis[1], xaxis[0])), self.goal)
        settled = float(np.linalg.norm(body.cvel[3:])) < SETTLED_SPEED
        done = settled and self.task.is_done(dx, dy, dpsi)
        if done and np.isnan(self.completion_time):
            self.completion_time = time
        info: dict[str, Any] = {
            "is_success": bool(done),
            "final_cost": push_metric(dx, dy, dpsi),
            "position_error": float(np.hypot(dx, dy)),
            "yaw_error": abs(dpsi),
            "time": time,
        }
        if done:
            info["completion_time"] = self.completion_time
        return info


class PandaPushTask(Task):
    """PandaPush's scene, the paper's cost and weights, randomization, MPPI and metrics.

    Args:
        goal_pose: 1 (0 deg) or 2 (90 deg).
        success_cost: the push is complete once the block has settled with the paper's metric
            at or below this value.
        **kwargs: ``weights``, ``mppi``, ``randomization``, ``planner`` (see :class:`Task`).
    """

    model_file = "panda_push/scene.xml"
    substeps = 2
    goal_dim = 3
    Weights = PushWeights
    # K = 192 still plans at 25 Hz on two CPU cores; the paper ran K = 500 on a GPU. Fewer
    # samples often stall the last centimetre of Pose 2 (benchmarks/NOTES.md).
    default_mppi = MPPIConfig(
        num_samples=192, horizon=8, sigma=0.6, gamma=1.0, beta=1.0, eta_min=5.0,
        eta_max=10.0, noise="halton", knots=3, num_variants=8,
    )
    default_randomization = Randomization(body_mass={"object": 0.3},
                                          geom_friction={"object": 0.3})
    # - options: Newton converges in a few iterations on this scene; the cap bounds the
    #   slowest world.
    # - compiler: the arm's base link and the stick have no joint; fused into world and link 7
    #   they leave the same dynamics with two kinematic-tree levels (GPU launches) fewer.
    # - warp: on a GPU every world waits for the slowest, and with K = 1024 some world needs
    #   the cap at nearly every step, so the copy runs a fixed 5 iterations without
    #   conditional graph nodes (3 or 4 make the pushing rollouts wrong enough that pushes
    #   fail). The buffers hold what a push needs (the engine raises if a rollout overflows).
    # - mjx: the same cap (its vmapped loop runs until the slowest world converges).
    default_planner = PlannerSettings(
        options={"iterations": 10, "ls_iterations": 10},
        compiler={"fusestatic": True},
        warp=WarpSettings(iterations=5, graph_conditional=False, nconmax=16, njmax=64),
        mjx=MjxSettings(iterations=5),
    )
    randomize_world = True  # the paper draws the world's block too
    default_reward_weights: ClassVar[Any] = PushRewardWeights()
    feature_maps: ClassVar[tuple[str, ...]] = ("push",)
    camera: ClassVar[Mapping[str, Any]] = {
        "distance": 1.6, "elevation": -45.0, "azimuth": 180.0,
        "lookat": np.array([0.5, 0.0, 0.0])}

    def __init__(self, goal_pose: int = 1, success_cost: float = 0.02, **kwargs: Any) -> None:
        if goal_pose not in POSES:
            raise ValueError(f"goal_pose must be one of {sorted(POSES)}, got {goal_pose!r}")
        self.goal_pose = goal_pose
        self.success_cost = positive("success_cost", success_cost)
        super().__init__(**kwargs)

    def spec(self) -> mujoco.MjSpec:
        scene = mujoco.MjSpec.from_file(asset_path(self.model_file))
        attach_robot(scene, panda_spec("stick", "velocity"), prefix="panda/")
        return scene

    def cost_terms(self, traj: Trajectory, controls: jax.Array,
                   goal: jax.Array) -> Mapping[str, jax.Array]:
        w = self.weights
        terms = push_cost_terms(traj, goal, w)
        tip = traj.sensor("ee_pos")
        zaxis = traj.sensor("ee_zaxis")  # the stick's axis; straight down is (0, 0, -1)
        terms["ee_tilt"] = w.ee_tilt * jnp.linalg.norm(zaxis[..., :2], axis=-1)
        terms["ee_height"] = w.ee_height * jnp.abs(tip[..., 2] - w.ee_height_target)
        return terms

    # ------------------------------------------------------------------ what a variant changes

    def draw_goal(self, rng: np.random.Generator) -> np.ndarray:
        """(3,) goal pose x, y, yaw for this episode."""
        return np.array(POSES[self.goal_pose], dtype=float)

    def yaw_error(self, yaw: float, goal: np.ndarray) -> float:
        """Signed yaw error of the object against the goal [rad]."""
        return float(wrap_angle(yaw - goal[2]))

    def is_done(self, dx: float, dy: float, dpsi: float) -> bool:
        """Whether the (settled) object counts as pushed into place."""
        return push_metric(dx, dy, dpsi) <= self.success_cost

    # ------------------------------------------------------------------ episodes

    def sample_episode(self, model: mujoco.MjModel, rng: np.random.Generator) -> Episode:
        qpos = np.zeros(self.nq)
        arm = [model.joint(f"panda/{name}").qposadr[0] for name in PANDA_JOINTS]
        qpos[arm] = PANDA_HOME + rng.uniform(-0.05, 0.05, 7)
        x, y, yaw = OBJECT_START
        x, y = x + rng.uniform(-0.01, 0.01), y + rng.uniform(-0.01, 0.01)
        yaw += rng.uniform(-0.05, 0.05)
        start = model.joint("object").qposadr[0]
        qpos[start:start + 3] = (x, y, OBJECT_HALF_HEIGHT)
        qpos[start + 3:start + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        return Episode(qpos, np.zeros(self.nv), self.draw_goal(rng))

    def show_goal(self, model: mujoco.MjModel, data: mujoco.MjData, goal: np.ndarray) -> None:
        x, y, yaw = goal
        data.mocap_pos[0] = (x, y, 0.0)
        data.mocap_quat[0] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))

    def episode_metrics(self, model: mujoco.MjModel, data: mujoco.MjData,
                        episode: Episode) -> EpisodeMetrics:
        return PushMetrics(self, episode.goal)

    # ------------------------------------------------------------------ rewards for RL

    def push_distances(self, model: mujoco.MjModel, data: mujoco.MjData,
                       goal: np.ndarray) -> dict[str, float]:
        """The shaped reward's distances at ``data`` (see the module docstring): approach [m],
        align (cos(alpha) + 1), push [m], yaw [rad], height [m]."""
        tip = data.site("panda/ee").xpos
        body = data.body("object")
        xaxis = body.xmat.reshape(3, 3)[:, 0]
        robot_rel, goal_rel = tip[:2] - body.xpos[:2], goal[:2] - body.xpos[:2]
        return {"approach": float(np.linalg.norm(tip - body.xpos)),
                "align": push_alignment(robot_rel, goal_rel),
                "push": float(np.linalg.norm(goal_rel)),
                "yaw": abs(self.yaw_error(float(np.arctan2(xaxis[1], xaxis[0])), goal)),
                "height": abs(float(tip[2]) - OBJECT_HALF_HEIGHT)}

    def shaped_reward(self, model: mujoco.MjModel, data: mujoco.MjData, episode: Episode,
                      weights: PushRewardWeights) -> EpisodeReward:
        """The shaped reward of the module docstring."""
        goal = np.asarray(episode.goal, dtype=float)
        scale = np.maximum(np.abs(self.ctrl_low), np.abs(self.ctrl_high))
        return PushReward(weights, lambda d: self.push_distances(model, d, goal), data, scale)

    # ------------------------------------------------------------------ RL hooks

    def rl_features(self, name: str) -> RLFeatures:
        """``push`` (34,): the stick tip (3), tip - block (3), goal - block in xy (2) and its
        length, sin and cos of the block's yaw error (2), the stick's axis (3), the arm's qpos
        (7) and qvel (7), the block's velocity (6). The tip, the block's pose and the stick's
        axis from the model's kinematics at the observation's qpos (MuJoCo C only)."""
        if name not in self.feature_maps:
            return super().rl_features(name)
        model = self.spec().compile()
        data = mujoco.MjData(model)
        tip_site, block = model.site("panda/ee").id, model.body("object").id
        arm_q = np.array([model.joint(f"panda/joint{i}").qposadr[0] for i in range(1, 8)])
        arm_v = np.array([model.joint(f"panda/joint{i}").dofadr[0] for i in range(1, 8)])
        block_v = int(model.joint("object").dofadr[0])

        def inputs(obs: np.ndarray) -> dict[str, np.ndarray]:
            data.qpos[:] = self.split_obs(obs).qpos
            mujoco.mj_kinematics(model, data)
            return {"tip": data.site_xpos[tip_site].copy(), "centre": data.xpos[block].copy(),
                    "xaxis": data.xmat[block].reshape(3, 3)[:, 0].copy(),
                    "axis": data.site_xmat[tip_site].reshape(3, 3)[:, 2].copy()}

        def compute(obs: jax.Array, arrays: Mapping[str, Any]) -> jax.Array:
            qpos, qvel, goal, _ = split(self, obs)
            tip, centre = jnp.asarray(arrays["tip"]), jnp.asarray(arrays["centre"])
            xaxis = jnp.asarray(arrays["xaxis"])
            to_goal = goal[:2] - centre[:2]
            dyaw = wrap_angle(jnp.arctan2(xaxis[1], xaxis[0]) - goal[2])
            return jnp.concatenate([tip, tip - centre, to_goal, jnp.linalg.norm(to_goal)[None],
                                    jnp.stack([jnp.sin(dyaw), jnp.cos(dyaw)]),
                                    jnp.asarray(arrays["axis"]), qpos[arm_q], qvel[arm_v],
                                    qvel[block_v:block_v + 6]])

        return RLFeatures("push", 34, compute, inputs)
