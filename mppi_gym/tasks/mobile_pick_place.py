"""MobilePickPlace: a mobile manipulator picks a cube from a table and places it at a goal.

## Description
The paper's whole-body prehensile manipulation (section IV-B, "Prehensile manipulation with
whole-body control"): the omnidirectional base carrying the torque-controlled Panda and its
two-finger hand (:func:`~mppi_gym.robots.mobile_manipulator.mobile_manipulator_spec`, 12 DOF)
moves a 5 cm cube (0.15 kg) from table 0 to an [x, y, z] goal, by default on table 1. All 11
controls are sampled at once: there are no scripted phases, no pre-grasp poses and no base
goals. If the cube falls, the same cost makes the robot pick it again from the floor. The cube
has its mass and friction drawn +-30 % and its size with 5 mm Gaussian noise (the paper's
mobile randomization), in every rollout and in the world.

Starts and goal: the robot at the origin facing +x (+-2 cm, +-0.05 rad), its arm in Franka's
ready pose (+-0.05 rad), the hand open; the cube on table 0 (centre (1.0, 0), top 0.4 m) at
(0.85, 0) +-2 cm, yaw +-0.3 rad; the goal on table 1 (centre (0, 1.25), top 0.4 m) at
(0, 1.1, 0.425), 1.4 m away: the base must drive, turn the arm round and reach.

## Observation (40,)
qpos (19: cube free joint 7, base x, y, yaw, arm 7, fingers 2), qvel (18: 6 + 12), goal (3:
x, y, z).

## Action (11,)
Base velocity (3: vx, vy in [-1, 1] m/s, wz in [-1.5, 1.5] rad/s), arm torques (7: joints 1-4
in [-87, 87] N m, 5-7 in [-12, 12] N m), hand force (1, the fingers are coupled: [-70, 70] N);
dt = 0.04 s (two 0.02 s physics steps).

## Cost (:class:`PickPlaceWeights`)
The paper's ``C_pick = C_dist + C_pose + C_coll + C_vel``, each term a smooth function of the
rolled-out state (no phases)::

    C_dist = w_t (1 - placed) ||p_EE - p_O|| + w_r placed max(0, 0.1 - ||p_EE - p_O||)
           + w_Op ||p_G' - p_O|| - w_at exp(-(||p_G - p_O|| / 0.05)^2)
    C_pose = w_arm ||q_arm - q_home||^2 / 7              arm posture
           + w_grip (1 - 2 near (1 - placed)) c_grip   gripper posture
           + w_ori (1 + z_EE . e_z) / 2                hand pointing down
           + w_yaw sin^2(2 (psi_EE - psi_O))            fingers square to the cube's faces
           + w_h max(0, z_O - 0.01 - z_EE)             the hand no lower than the cube
    C_coll = w_c F_table                               force of the robot on either table [N]
    C_vel  = w_va ||dq_arm||^2 + w_vb ||(v_base, w_base)||

with p_EE the point between the fingertips, p_O the cube's centre, p_G the goal and
``c_grip = (0.08 - width) / 0.08`` how far the hand is closed. The switches are sigmoids:
``near = sigmoid((0.025 - ||p_EE - p_O||) / 0.004)`` (the cube between the fingers) and
``placed = sigmoid((0.03 - ||p_G - p_O||) / 0.005)`` (the cube at the goal). So the hand is
paid for closing on a cube between its fingers and charged for closing anywhere else, and an
open hand costs nothing, so that approaching the cube never costs more (a cost that asked an
open hand near the cube to close would hold the hand off it). Once the cube is at the goal the
hand is no longer drawn to it but 0.1 m away, and opens; the bonus ``w_at exp(..)`` pays for
what the hand gives up there (so that a held cube's cost falls all the way in) and draws the
cube the last centimetres. ``p_G'`` is the goal raised along a cone, ``z_G + (max(z_G, 0.4) +
0.1 - z_G) min(d_xy / 0.3, 1)`` with d_xy the cube's horizontal distance from the goal: a
carried cube is lifted 0.1 m above the tables and comes down onto the goal from above rather
than being dragged into a table's side (where the straight line leads). ``F_table`` is read
from a contact sensor on an invisible copy of each table that collides with the robot only
(the cube rests on the visible one), so the cube's weight on a table is never a collision.

The paper gives no weights for this task; those of :class:`PickPlaceWeights` are chosen here,
each with its reason (the runs: benchmarks/NOTES.md, "Task tuning history"). MPPI: K = 1024,
T = 12, for a GPU (the paper: K = 750 at 25 Hz); on a CPU pass fewer samples
(``--samples``). For 50 Hz on a GPU, ``--horizon 10 --planner-option options.cone=0``
(pyramidal friction cones) is a cheaper copy that keeps the picks and takes longer to make
them (the runs: benchmarks/NOTES.md, "Second device round").

## Reward for RL (``reward="shaped"``)
The push reward's potentials on the hand's and the cube's distances
(:meth:`MobilePickPlaceTask.shaped_reward`, :data:`PICK_PLACE_REWARD`). No RL feature map.

## Success
The cube within 0.03 m of the goal, released (neither finger nor the hand touches it) and at
rest (slower than 0.05 m/s); success ends the episode (750 control steps at most). The metrics
(``info``): ``is_success``, ``goal_distance`` [m], ``cube_speed`` [m/s], ``grasped`` (both
pads touch the cube), ``released``, ``lifted`` (the cube off every support), ``drops`` (times
a lifted cube fell to the floor), ``table_contact_count`` (steps the robot touched a table),
``time`` [s] and, once reached, ``time_to_success`` [s].

## Options (``gym.make(id, ...)``, :class:`MobilePickPlaceTask`)
``goal``: any [x, y, z] where a cube can rest: on a table top (z = 0.4 + 0.025) or on the floor
(z = 0.025), within the arm's reach of free floor; anything else raises a ValueError (default
(0, 1.1, 0.425)); ``weights``, ``mppi``, ``randomization``, ``planner``.

## Version history
- v0: the paper's task in MuJoCo, with the weights of :class:`PickPlaceWeights`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.engines.base import Trajectory
from mppi_gym.randomization import Randomization
from mppi_gym.robots import PANDA_HOME, attach_robot
from mppi_gym.robots.mobile_manipulator import MOBILE_MANIPULATOR_JOINTS, mobile_manipulator_spec
from mppi_gym.settings import MPPIConfig, PlannerSettings, WarpSettings
from mppi_gym.tasks.base import Episode, EpisodeMetrics, Task
from mppi_gym.tasks.costs import contact_normal_force
from mppi_gym.tasks.pick_place_scene import (
    CUBE_START,
    GOAL,
    HAND_GEOMS,
    TABLE_HEIGHT,
    TABLES,
    check_goal,
    scene_xml,
)
from mppi_gym.tasks.rewards import EpisodeReward, PushReward, PushRewardWeights

GRIPPER_OPEN = 0.08  # the hand's full opening [m]
POSITION_TOL, REST_SPEED = 0.03, 0.05  # success: [m], [m/s]
# The smooth switches of the cost [m]: the hand closes within NEAR of the cube's centre and
# opens within PLACED of the goal; the cube's target rises from the goal along a cone to
# CARRY_CLEARANCE above the higher of the tables and the goal, CARRY_RADIUS away horizontally.
NEAR, NEAR_SCALE = 0.025, 0.004
PLACED, PLACED_SCALE = 0.03, 0.005
WELL = 0.05  # the radius of the bonus for the cube at the goal
CARRY_CLEARANCE, CARRY_RADIUS = 0.1, 0.3
RETREAT = 0.1  # the hand's distance from a placed cube
# The shaped RL reward (reward="shaped"): the push reward's potentials on a pick, the hand to the
# cube (approach, and to its height) and the cube to the goal (push, 3-D); no align or yaw stage.
PICK_PLACE_REWARD = PushRewardWeights(approach=5.0, align=0.0, push=20.0, yaw=0.0, height=2.0)


@dataclasses.dataclass(frozen=True)
class PickPlaceWeights:
    """The cost weights, chosen here (the paper gives none for this task), each with its
    reason (the runs, on the CPU at K = 128 and 256: benchmarks/NOTES.md, "Task tuning
    history"):

    - robot_to_object (w_t) 6 per m: a centimetre nearer the cube outweighs the spread of the
      other terms over the samples, so the hand does not hover off it.
    - object_to_goal (w_Op) 4 per m: a held cube's progress. at_goal (w_at) 4: the bonus (a
      well 5 cm wide) must grow faster, as a held cube nears the goal, than ``placed`` turns
      the hand's pay for closing into a charge; with 4 a held cube falls all the way in for a
      cube down to 3.5 cm wide, and letting go costs less than holding from 2.7 cm in.
    - retreat (w_r) 2 per m: a placed cube is let go and left; the hand stays off it.
    - gripper 1 (per full closing): closing on a cube between the fingers is worth more than
      the noise in the arm's pose terms.
    - ee_orientation 3, ee_yaw 0.3: the hand must point down to grasp; the yaw term is small, a
      cube turned 45 deg still fits the 8 cm opening.
    - ee_height 10 per m: the hand below the cube's centre would press it into the table.
    - arm_pose 0.5 (per rad^2, mean over joints): the base stops near enough that the arm need
      not stretch to its limit to put the cube down.
    - collision (w_c) 0.1 per N: a hand resting on a table (~10 N) costs as much as 0.25 m of
      distance, a brush of the edge little.
    - arm_velocity 0.1 per (rad/s)^2, base_velocity 0.1 per m/s (and rad/s): torque control
      with sampled torques jitters, and without a quadratic speed cost a held cube is swung
      and thrown (linear costs pay for any speed).
    """

    robot_to_object: float = 6.0
    object_to_goal: float = 4.0
    at_goal: float = 4.0
    retreat: float = 2.0
    gripper: float = 1.0
    ee_orientation: float = 3.0
    ee_yaw: float = 0.3
    ee_height: float = 10.0
    arm_pose: float = 0.5
    collision: float = 0.1
    arm_velocity: float = 0.1
    base_velocity: float = 0.1




class PickPlaceMetrics(EpisodeMetrics):
    """Success and metrics of one episode (see the module docstring for the entries)."""

    def __init__(self, model: mujoco.MjModel, goal: np.ndarray) -> None:
        self.goal = np.asarray(goal, dtype=float)
        self.cube = model.geom("cube").id
        self.hand = {model.geom(f"robot/{g}").id for g in HAND_GEOMS}
        self.pads = {model.geom(f"robot/{g}").id for g in HAND_GEOMS[:2]}
        self.supports = {model.geom(n).id for n in ("floor", *TABLES)}
        self.floor = model.geom("floor").id
        self.sensors = [f"contact_{name}" for name in TABLES]
        self.table_contact_count = 0
        self.drops = 0
        self.was_lifted = False
        self.time_to_success = math.nan

    def touching(self, data: mujoco.MjData) -> set[int]:
        """Ids of the geoms in contact with the cube."""
        geom = data.contact.geom  # (ncon, 2)
        return {int(g) for g in (*geom[geom[:, 0] == self.cube, 1],
                                 *geom[geom[:, 1] == self.cube, 0])}

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, time: float) -> dict[str, Any]:
        body = data.body("cube")
        distance = float(np.linalg.norm(body.xpos - self.goal))
        speed = float(np.linalg.norm(body.cvel[3:]))
        touching = self.touching(data)
        released = not (touching & self.hand)
        grasped = self.pads <= touching
        lifted = not (touching & self.supports)
        if self.was_lifted and self.floor in touching and not lifted:
            self.drops += 1
        self.was_lifted = lifted
        self.table_contact_count += int(any(data.sensor(s).data[0] > 0 for s in self.sensors))
        success = distance <= POSITION_TOL and released and speed <= REST_SPEED
        if success and math.isnan(self.time_to_success):
            self.time_to_success = time
        info: dict[str, Any] = {
            "is_success": bool(success), "goal_distance": distance, "cube_speed": speed,
            "grasped": bool(grasped), "released": bool(released), "lifted": bool(lifted),
            "drops": self.drops, "table_contact_count": self.table_contact_count, "time": time}
        if not math.isnan(self.time_to_success):
            info["time_to_success"] = self.time_to_success
        return info




class MobilePickPlaceTask(Task):
    """MobilePickPlace's model, cost, randomization, MPPI defaults, episodes and metrics (see
    the module docstring).

    Args:
        goal: [x, y, z] of the cube's goal; None: on table 1. See :func:`check_goal`.
        **kwargs: ``weights``, ``mppi``, ``randomization``, ``planner`` (see :class:`Task`).
    """

    substeps = 2
    goal_dim = 3
    Weights: ClassVar[type] = PickPlaceWeights
    # T = 12 (0.48 s) sees a grasp or a lift through; sigma per control: base 0.3 m/s, arm
    # torques about one rad/s's worth against the joint damping, the hand 30 N.
    default_mppi = MPPIConfig(
        num_samples=1024, horizon=12, sigma=(0.3, 0.3, 0.3, 6, 6, 5, 5, 1.2, 1.2, 0.8, 30.0),
        gamma=1.0, beta=1.0, eta_min=5.0, eta_max=10.0, noise="halton", knots=4, num_variants=8)
    default_randomization = Randomization(body_mass={"cube": 0.3}, geom_friction={"cube": 0.3},
                                          geom_size={"cube": 0.005})
    # - options: Newton converges in a few iterations; the cap bounds the slowest world. On a
    #   CPU at K 256 a cap of 4 or 5 drops or lets go of the cube (benchmarks/NOTES.md).
    # - warp: with K = 1024 some world needs the cap at nearly every step, so the conditional
    #   loop ran 10 iterations for all; a fixed 5 without conditional graph nodes keeps every
    #   pick of three held-out seed sets (30/30) and makes an act 1.3x faster. The buffers
    #   hold 2-3x the most contacts (43) and constraint rows (133) of a world that the CPU
    #   planner's rollouts reached; the bound from every geom pair (432, 1315) costs time in
    #   the solver's row-sized kernels (the engine raises if a rollout overflows).
    default_planner = PlannerSettings(
        options={"iterations": 10, "ls_iterations": 10},
        warp=WarpSettings(iterations=5, graph_conditional=False, nconmax=96, njmax=400))
    randomize_world = True
    default_reward_weights: ClassVar[Any] = PICK_PLACE_REWARD
    camera: ClassVar[Mapping[str, Any]] = {"distance": 3.5, "elevation": -40.0,
                                           "azimuth": 200.0, "lookat": np.array([0.4, 0.5, 0.3])}

    def __init__(self, goal: Sequence[float] | None = None, **kwargs: Any) -> None:
        self.goal = check_goal(GOAL if goal is None else goal)
        super().__init__(**kwargs)
        model = self.spec().compile()
        joints = [model.joint(f"robot/{j}") for j in MOBILE_MANIPULATOR_JOINTS[:10]]
        self._arm_qpos = np.array([j.qposadr[0] for j in joints[3:]])
        self._arm_dof = np.array([j.dofadr[0] for j in joints[3:]])
        self._base_dof = np.array([j.dofadr[0] for j in joints[:3]])

    def spec(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec.from_string(scene_xml())
        attach_robot(spec, mobile_manipulator_spec(), prefix="robot/")
        return spec

    def cost_terms(self, traj: Trajectory, controls: jax.Array,
                   goal: jax.Array) -> Mapping[str, jax.Array]:
        w = self.weights
        ee = traj.sensor("ee_pos")
        obj = traj.sensor("object_pos")
        reach = jnp.linalg.norm(ee - obj, axis=-1)
        place = jnp.linalg.norm(goal - obj, axis=-1)
        # The cube's target: the goal, raised along a cone the farther the cube is from it
        # horizontally (up to CARRY_CLEARANCE above the higher of the tables and the goal), so
        # a carried cube clears table edges and comes down onto the goal from above.
        lift = jnp.minimum(jnp.linalg.norm(goal[:2] - obj[..., :2], axis=-1) / CARRY_RADIUS, 1.0)
        target_z = goal[2] + (jnp.maximum(goal[2], TABLE_HEIGHT) + CARRY_CLEARANCE - goal[2]) * lift
        carry = jnp.sqrt(jnp.sum((goal[:2] - obj[..., :2]) ** 2, axis=-1)
                         + (target_z - obj[..., 2]) ** 2)
        near = jax.nn.sigmoid((NEAR - reach) / NEAR_SCALE)
        placed = jax.nn.sigmoid((PLACED - place) / PLACED_SCALE)
        close = near * (1.0 - placed)
        closed = (GRIPPER_OPEN - traj.sensor("gripper_width")[..., 0]) / GRIPPER_OPEN
        ee_x, obj_x = traj.sensor("ee_xaxis"), traj.sensor("object_xaxis")
        dyaw = jnp.arctan2(ee_x[..., 1], ee_x[..., 0]) - jnp.arctan2(obj_x[..., 1], obj_x[..., 0])
        arm = traj.qpos[..., self._arm_qpos] - jnp.asarray(PANDA_HOME)
        force = contact_normal_force(traj, [f"contact_{name}" for name in TABLES])
        return {
            # Once the cube is at the goal the hand is no longer drawn to it but away from it.
            "robot_to_object": w.robot_to_object * (1.0 - placed) * reach
            + w.retreat * placed * jnp.maximum(RETREAT - reach, 0.0),
            "object_to_goal": w.object_to_goal * carry - w.at_goal * jnp.exp(-(place / WELL) ** 2),
            "gripper": w.gripper * (1.0 - 2.0 * close) * closed,
            "ee_orientation": w.ee_orientation * (1.0 + traj.sensor("ee_zaxis")[..., 2]) / 2.0,
            "ee_yaw": w.ee_yaw * jnp.sin(2.0 * dyaw) ** 2,
            "ee_height": w.ee_height * jnp.maximum(obj[..., 2] - 0.01 - ee[..., 2], 0.0),
            "arm_pose": w.arm_pose * jnp.mean(arm ** 2, axis=-1),
            "collision": w.collision * force,
            "arm_velocity": w.arm_velocity * jnp.sum(traj.qvel[..., self._arm_dof] ** 2, axis=-1),
            "base_velocity": w.base_velocity * jnp.linalg.norm(
                traj.qvel[..., self._base_dof], axis=-1),
        }

    # ------------------------------------------------------------------ episodes

    def sample_episode(self, model: mujoco.MjModel, rng: np.random.Generator) -> Episode:
        qpos = model.qpos0.copy()

        def put(joint: str, value: float) -> None:
            qpos[model.joint(f"robot/{joint}").qposadr[0]] = value

        put("x", rng.uniform(-0.02, 0.02))
        put("y", rng.uniform(-0.02, 0.02))
        put("yaw", rng.uniform(-0.05, 0.05))
        for joint, q in zip(MOBILE_MANIPULATOR_JOINTS[3:10], PANDA_HOME, strict=True):
            put(joint, q + rng.uniform(-0.05, 0.05))
        put("panda/gripper/finger_left", GRIPPER_OPEN / 2)
        put("panda/gripper/finger_right", GRIPPER_OPEN / 2)
        half = float(model.geom("cube").size[2])  # the world's (possibly randomized) cube
        yaw = rng.uniform(-0.3, 0.3)
        adr = model.joint("cube").qposadr[0]
        qpos[adr:adr + 3] = (CUBE_START[0] + rng.uniform(-0.02, 0.02),
                             CUBE_START[1] + rng.uniform(-0.02, 0.02), TABLE_HEIGHT + half)
        qpos[adr + 3:adr + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        return Episode(qpos, np.zeros(self.nv), self.goal.copy())

    def show_goal(self, model: mujoco.MjModel, data: mujoco.MjData, goal: np.ndarray) -> None:
        data.mocap_pos[0] = goal

    def episode_metrics(self, model: mujoco.MjModel, data: mujoco.MjData,
                        episode: Episode) -> EpisodeMetrics:
        return PickPlaceMetrics(model, episode.goal)

    def shaped_reward(self, model: mujoco.MjModel, data: mujoco.MjData, episode: Episode,
                      weights: PushRewardWeights) -> EpisodeReward:
        """:class:`~mppi_gym.tasks.rewards.PushReward` with a pick's distances: the hand to the
        cube (3-D) and to its height, the cube to the goal (3-D); see :data:`PICK_PLACE_REWARD`."""
        goal = np.asarray(episode.goal, dtype=float)

        def distances(d: mujoco.MjData) -> dict[str, float]:
            ee, cube = d.sensor("ee_pos").data, d.sensor("object_pos").data
            return {"approach": float(np.linalg.norm(ee - cube)), "align": 0.0,
                    "push": float(np.linalg.norm(goal - cube)), "yaw": 0.0,
                    "height": abs(float(ee[2] - cube[2]))}

        scale = np.maximum(np.abs(self.ctrl_low), np.abs(self.ctrl_high))
        return PushReward(weights, distances, data, scale)
