"""PandaReach: the 7-DOF Panda reaching a random goal among five random obstacles.

## Description
The paper's benchmark 2 (localPlannerBench, Panda): a goal for the flange (site ``panda/ee``)
drawn in the workspace in front of the robot, at least 0.25 m from the start, and five spheres
drawn in the same workspace, as localPlannerBench does, touching neither the arm at its start
nor the goal (a reachability check keeps only layouts where an arm pose reaches the goal
without touching an obstacle).

## Observation (37,)
qpos (7), qvel (7), goal (3: x, y, z), scene (20: obstacles 5 x (x, y, z, radius)).

## Action (7,)
Joint-velocity commands [rad/s]: joints 1-4 in [-2.175, 2.175], joints 5-7 in [-2.61, 2.61];
dt = 0.04 s (two 0.02 s physics steps).

## Cost (:class:`ReachWeights`)
Per control step ``w_goal ||p_EE - p_G||`` (w_goal 1 per m) plus ``w_collision sum F_obst``
(w_collision 10 per N), F_obst the contact normal force on each obstacle read by its MuJoCo
``contact`` sensor, as for the point robot. MPPI: K = 512, T = 10.

## Reward for RL (``gym.make(id, reward="shaped")``, :mod:`mppi_gym.tasks.rewards`)
Per step ``20 (gamma phi(s') - phi(s))`` with ``phi = -`` the end effector's distance to the
goal [m] (reaches are 0.25-0.8 m, so the progress of a whole reach is about the success bonus),
``+10`` on success, ``-2`` on every step an obstacle touches the arm, ``-0.01 mean((qdot_cmd /
qdot_max)^2)`` over the joint-velocity commands and ``-0.05`` per step; ``gamma`` = 0.99
unless ``reward_weights=GoalRewardWeights(gamma=...)`` sets the learner's. A clearance weight
(``GoalRewardWeights(clearance=w, clearance_margin=m)``, off by default) adds ``-w max(0, 1 -
d / m)`` per step, d the arm's distance to the nearest obstacle [m]. RL feature maps:
``reach`` and ``reach_links`` (:meth:`PandaReachTask.rl_features`).

## Success
The end effector within 0.05 m of the goal without ever touching an obstacle; reaching the
goal ends the episode either way (100 control steps at most).

## Options (``gym.make(id, ...)``, :class:`PandaReachTask`)
``radius_range`` (obstacle radii, 0.05-0.12 m), ``goal_clearance`` (0.1 m: no obstacle
surface nearer the goal); ``weights``, ``mppi``, ``randomization``, ``planner``.

## Version history
- v0: the paper's benchmark in MuJoCo (contact-sensor collision cost).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.engines.base import FieldEdits, Trajectory
from mppi_gym.engines.model_edits import apply_edits, primitive_geom_edits
from mppi_gym.robots import PANDA_HOME, attach_robot, panda_spec
from mppi_gym.settings import MPPIConfig, PlannerSettings
from mppi_gym.tasks.base import Episode, EpisodeMetrics, Task, asset_path
from mppi_gym.tasks.checks import positive, positive_range
from mppi_gym.tasks.costs import contact_normal_force
from mppi_gym.tasks.fabrics import FabricsProblem, panda_problem
from mppi_gym.tasks.features import ArmGaps, RLFeatures, obstacle_features, split
from mppi_gym.tasks.metrics import ObstacleCourseMetrics
from mppi_gym.tasks.rewards import (
    EpisodeReward,
    GoalRewardWeights,
    GoalTest,
    contact_addresses,
    goal_reward,
)

NUM_OBSTACLES = 5
OBSTACLES = [f"obstacle{i}" for i in range(NUM_OBSTACLES)]
CONTACT_SENSORS = [f"contact_{name}" for name in OBSTACLES]
# Goals are drawn in this box in front of the robot [m], at least MIN_GOAL_DISTANCE from the start.
GOAL_LOW = np.array([0.3, -0.4, 0.25])
GOAL_HIGH = np.array([0.65, 0.4, 0.7])
MIN_GOAL_DISTANCE = 0.25
# Obstacle centres are drawn in this box [m].
OBSTACLE_LOW = np.array([0.1, -0.6, 0.1])
OBSTACLE_HIGH = np.array([0.8, 0.6, 0.9])
EE_SITE = "panda/ee"
# The reach_links features' cap [m] on an obstacle's gap to the arm (mj_geomDistance's distmax).
FAR = 2.0


@dataclasses.dataclass(frozen=True)
class ReachWeights:
    """Distance of the end effector to the goal (per m), obstacle contact force (per N)."""

    goal: float = 1.0
    collision: float = 10.0


class PandaReachTask(Task):
    """PandaReach's model, cost, MPPI defaults, episodes and metrics.

    Args:
        radius_range: obstacle radius range [m].
        goal_clearance: no obstacle comes within this distance [m] of the goal (beyond its
            radius), so the goal stays reachable.
        **kwargs: ``weights``, ``mppi``, ``randomization``, ``planner`` (see :class:`Task`).
    """

    model_file = "panda_reach/scene.xml"
    substeps = 2
    goal_dim = 3
    scene_dim = 4 * NUM_OBSTACLES
    Weights = ReachWeights
    # K = 512 and a 0.4 s horizon (T = 10) reach fastest on two CPU cores with an act time
    # within the paper's solver time (the alternatives tried: benchmarks/NOTES.md).
    default_mppi = MPPIConfig(
        num_samples=512, horizon=10, sigma=2.0, gamma=1.0, beta=1.0, eta_min=2.0,
        eta_max=5.0, noise="halton", knots=3, num_variants=1,
    )
    # The base link has no joint: fused into the world it is one GPU kernel level fewer.
    default_planner = PlannerSettings(compiler={"fusestatic": True})
    camera: ClassVar[Mapping[str, Any]] = {
        "distance": 2.2, "elevation": -25.0, "azimuth": 150.0,
        "lookat": np.array([0.4, 0.0, 0.4])}
    goal_radius = 0.05
    default_reward_weights = GoalRewardWeights(progress=20.0, success=10.0, contact=2.0,
                                               effort=0.01, time=0.05)
    feature_maps = ("reach", "reach_links")
    # Velocity servos 3x stiffer than the model's default (which never saturates torque):
    # reaching has no contact to be compliant in, and a stiff servo follows the plan at once.
    servo_gains: tuple[float, ...] | None = (60.0, 60.0, 60.0, 60.0, 7.0, 7.0, 7.0)

    def __init__(self, radius_range: tuple[float, float] = (0.05, 0.12),
                 goal_clearance: float = 0.1, **kwargs: Any) -> None:
        self.radius_range = positive_range("radius_range", radius_range)
        self.goal_clearance = positive("goal_clearance", goal_clearance)
        super().__init__(**kwargs)
        self._ik_starts: np.ndarray | None = None

    def spec(self) -> mujoco.MjSpec:
        scene = mujoco.MjSpec.from_file(asset_path(self.model_file))
        attach_robot(scene, panda_spec("none", "velocity", kv=self.servo_gains), prefix="panda/")
        return scene

    def cost_terms(self, traj: Trajectory, controls: jax.Array,
                   goal: jax.Array) -> Mapping[str, jax.Array]:
        w = self.weights
        distance = jnp.linalg.norm(traj.sensor("ee_pos") - goal, axis=-1)
        force = contact_normal_force(traj, CONTACT_SENSORS)
        return {"goal": w.goal * distance, "collision": w.collision * force}

    def scene_edits(self, model: mujoco.MjModel, scene: np.ndarray) -> FieldEdits:
        obstacles = np.asarray(scene, dtype=float).reshape(NUM_OBSTACLES, 4)
        size = np.column_stack([obstacles[:, 3], np.zeros((NUM_OBSTACLES, 2))])
        return primitive_geom_edits(model, OBSTACLES, obstacles[:, :3], size)

    # ------------------------------------------------------------------ episodes

    def sample_episode(self, model: mujoco.MjModel, rng: np.random.Generator) -> Episode:
        for _ in range(100):
            qpos = PANDA_HOME + rng.uniform(-0.05, 0.05, 7)
            start = self._ee_position(model, qpos)
            goal = rng.uniform(GOAL_LOW, GOAL_HIGH)
            if np.linalg.norm(goal - start) < MIN_GOAL_DISTANCE:
                continue
            obstacles: list[np.ndarray] = []
            for _ in range(10_000):
                if len(obstacles) == NUM_OBSTACLES:
                    break
                r = rng.uniform(*self.radius_range)
                centre = rng.uniform(OBSTACLE_LOW, OBSTACLE_HIGH)
                # The goal must stay reachable: no obstacle within a hand's width of it.
                if np.linalg.norm(centre - goal) < r + self.goal_clearance:
                    continue
                obstacles.append(np.array([*centre, r]))
            else:
                raise RuntimeError(
                    f"could not place {NUM_OBSTACLES} obstacles of radius_range="
                    f"{self.radius_range} at least goal_clearance={self.goal_clearance} from the "
                    "goal inside the obstacle region; shrink one of them")
            scene = np.concatenate(obstacles)
            layout = self.with_scene(model, scene)
            # None may touch the arm at the start, and the goal must be reachable without one.
            if (not self.obstacle_contacts(layout, qpos)
                    and self.goal_is_reachable(layout, goal)):
                return Episode(qpos, np.zeros(7), goal, scene)
        raise RuntimeError("could not draw a start, goal and obstacles that do not touch and "
                           f"leave the goal reachable in 100 tries; shrink radius_range="
                           f"{self.radius_range} or goal_clearance={self.goal_clearance}")

    @staticmethod
    def _ee_position(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        return data.site(EE_SITE).xpos.copy()

    def with_scene(self, model: mujoco.MjModel, scene: np.ndarray
                   ) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """A copy of ``model`` with the obstacles of ``scene``, and data for it."""
        copy = model.__copy__()
        apply_edits(copy, self.scene_edits(copy, scene))
        return copy, mujoco.MjData(copy)

    @staticmethod
    def obstacle_contacts(layout: tuple[mujoco.MjModel, mujoco.MjData],
                          qpos: np.ndarray) -> int:
        """Contacts of the arm at ``qpos`` with the obstacles of ``layout``."""
        model, data = layout
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        obstacles = {model.geom(name).id for name in OBSTACLES}
        return sum(int(c.geom1 in obstacles or c.geom2 in obstacles)
                   for c in data.contact[: data.ncon])

    def goal_is_reachable(self, layout: tuple[mujoco.MjModel, mujoco.MjData],
                          goal: np.ndarray) -> bool:
        """Whether some arm configuration puts the flange within 0.8 goal radii of ``goal``
        without touching an obstacle (damped least-squares IK from fixed restarts).

        Without this check about one layout in a hundred has no such configuration at all,
        and no planner could succeed there. The restarts are fixed, so the episode's own
        random stream is untouched and every layout that passes is the one drawn before.
        """
        model, data = layout
        low, high = model.jnt_range[:7, 0], model.jnt_range[:7, 1]
        if self._ik_starts is None:
            # Home, then fixed draws over the joint ranges (their own generator).
            fixed = np.random.default_rng(0).uniform(low, high, (23, 7))
            self._ik_starts = np.vstack([PANDA_HOME, fixed])
        ee = model.site(EE_SITE).id
        jac = np.zeros((3, model.nv))
        for start in self._ik_starts:
            data.qpos[:7] = start
            for _ in range(100):
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)
                error = goal - data.site_xpos[ee]
                if np.linalg.norm(error) < 0.5 * self.goal_radius:
                    break
                mujoco.mj_jacSite(model, data, jac, None, ee)
                step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-3 * np.eye(3), error)
                data.qpos[:7] = np.clip(data.qpos[:7] + 0.5 * step[:7], low, high)
            mujoco.mj_kinematics(model, data)
            close = np.linalg.norm(goal - data.site_xpos[ee]) < 0.8 * self.goal_radius
            if close and not self.obstacle_contacts(layout, data.qpos.copy()):
                return True
        return False

    # ------------------------------------------------------------------ world

    def show_goal(self, model: mujoco.MjModel, data: mujoco.MjData, goal: np.ndarray) -> None:
        data.mocap_pos[0] = goal

    @staticmethod
    def arm_geoms(model: mujoco.MjModel) -> list[int]:
        """The arm's collision geoms: those of any body but the world's (the obstacles') that
        collide; the set every arm-obstacle distance (metrics, rewards, features) reads."""
        return [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0
                and (model.geom_contype[g] or model.geom_conaffinity[g])]

    @staticmethod
    def clearance(model: mujoco.MjModel, distmax: float = 1.0
                  ) -> Callable[[mujoco.MjData], float]:
        """The smallest arm-obstacle distance [m] of a world's data (negative: penetration;
        ``distmax`` where none is nearer)."""
        obstacles = [model.geom(name).id for name in OBSTACLES]
        arm = PandaReachTask.arm_geoms(model)

        def clearance(d: mujoco.MjData) -> float:
            return float(min(mujoco.mj_geomDistance(model, d, geom, other, distmax, None)
                             for geom in obstacles for other in arm))

        return clearance

    def episode_metrics(self, model: mujoco.MjModel, data: mujoco.MjData,
                        episode: Episode) -> EpisodeMetrics:
        ee = model.site(EE_SITE).id
        return ObstacleCourseMetrics(data, episode.goal, self.goal_radius,
                                     position=lambda d: d.site_xpos[ee],
                                     clearance=self.clearance(model),
                                     contact_sensors=CONTACT_SENSORS)

    def shaped_reward(self, model: mujoco.MjModel, data: mujoco.MjData, episode: Episode,
                      weights: GoalRewardWeights) -> EpisodeReward:
        """The shaped reward of the module docstring: the end effector to the goal (with
        the arm's distance to the nearest obstacle for a clearance weight)."""
        ee = model.site(EE_SITE).id
        # Beyond the margin the term is 0: distances past it need not be computed exactly.
        near = self.clearance(model, distmax=max(weights.clearance_margin, 1e-6))
        return goal_reward(weights, data, lambda d: d.site_xpos[ee], episode.goal,
                           self.ctrl_low, self.ctrl_high, clearance=near)

    # ------------------------------------------------------------------ RL and fabrics hooks

    def goal_test(self, model: mujoco.MjModel) -> GoalTest:
        """The end effector (site ``panda/ee``) within :attr:`goal_radius` of the goal;
        contact: the obstacles' sensors; clearance in JAX: the arm's collision geoms."""
        ee = model.site(EE_SITE).id
        return GoalTest(lambda d: d.site_xpos[ee], float(self.goal_radius),
                        contact_addresses(model, CONTACT_SENSORS),
                        clearance_geoms=tuple(self.arm_geoms(model)))

    def rl_features(self, name: str) -> RLFeatures:
        """``reach`` (41,): qpos (7), qvel (7), goal - hand (3), |goal - hand|, hand (3), and
        per obstacle, nearest to the hand first: centre - hand (3) and the gap to its surface
        (5 x 4). The hand from the model's kinematics at the observation's qpos.

        ``reach_links`` (61,): the whole arm in view: ``reach``'s first 21, then per
        obstacle, nearest to the arm first: centre - hand (3), the gap to the hand (1), the
        arm's gap to its surface (1; the nearest of its collision geoms, capped at 2 m) and
        centre - the arm's nearest point (3) (5 x 8). Most touches of ``reach`` policies are
        the forearm's and the wrist's (links 5-7), which ``reach`` leaves the policy to infer
        through the kinematics. The arm's gaps: ``mj_geomDistance`` on MuJoCo C,
        :class:`~mppi_gym.tasks.features.ArmGaps` on MJX.
        """
        if name not in self.feature_maps:
            return super().rl_features(name)
        links = name == "reach_links"
        model = self.spec().compile()
        data = mujoco.MjData(model)
        ee = model.site(EE_SITE).id
        obstacle_ids = [model.geom(g).id for g in OBSTACLES]
        arm = self.arm_geoms(model)
        gaps = ArmGaps(model, arm, far=FAR)
        fromto = np.zeros(6)

        def inputs(obs: np.ndarray) -> dict[str, np.ndarray]:
            parts = self.split_obs(obs)
            if links:
                apply_edits(model, self.scene_edits(model, parts.scene))
            data.qpos[:] = parts.qpos
            mujoco.mj_kinematics(model, data)
            hand = data.site_xpos[ee].copy()
            if not links:
                return {"hand": hand}
            arm_gap, point = np.full(NUM_OBSTACLES, FAR), np.tile(hand, (NUM_OBSTACLES, 1))
            for i, geom in enumerate(obstacle_ids):
                for other in arm:
                    d = mujoco.mj_geomDistance(model, data, geom, other, FAR, fromto)
                    if d < arm_gap[i]:
                        # fromto: the obstacle's nearest point, then the arm geom's.
                        arm_gap[i], point[i] = d, fromto[3:]
            return {"hand": hand, "arm_gap": arm_gap, "arm_point": point}

        def mjx_inputs(kin: Any, obs: jax.Array) -> dict[str, jax.Array]:
            hand = kin.site_xpos[ee]
            if not links:
                return {"hand": hand}
            obstacles = split(self, obs)[3].reshape(-1, 4)
            arm_gap, point = gaps(kin, obstacles[:, :3], obstacles[:, 3])
            # None within reach: the hand.
            return {"hand": hand, "arm_gap": arm_gap,
                    "arm_point": jnp.where(jnp.isnan(point), hand, point)}

        def compute(obs: jax.Array, arrays: Mapping[str, Any]) -> jax.Array:
            qpos, qvel, goal, scene = split(self, obs)
            hand = jnp.asarray(arrays["hand"])
            to_goal = goal - hand
            obstacles = scene.reshape(-1, 4)
            centres, radii = obstacles[:, :3], obstacles[:, 3]
            head = [qpos, qvel, to_goal, jnp.linalg.norm(to_goal)[None], hand]
            if not links:
                return jnp.concatenate([*head, obstacle_features(centres, radii, hand)])
            arm_gap = jnp.asarray(arrays["arm_gap"])
            to_hand = centres - hand
            table = jnp.column_stack([to_hand, jnp.linalg.norm(to_hand, axis=1) - radii,
                                      arm_gap, centres - jnp.asarray(arrays["arm_point"])])
            order = jnp.argsort(arm_gap, stable=True)
            return jnp.concatenate([*head, table[order].ravel()])

        per_obstacle = 8 if links else 4
        return RLFeatures(name, self.nq + self.nv + 7 + per_obstacle * NUM_OBSTACLES, compute,
                          inputs, mjx_inputs, kinematics=True)

    def fabrics_problem(self, planner: Mapping[str, str]) -> FabricsProblem:
        """fabrics' ``examples/panda.py`` with ``panda_config.yaml``
        (:func:`~mppi_gym.tasks.fabrics.panda_problem`); the obstacles are the world's
        spheres."""
        return panda_problem(planner, self.spec().compile(), NUM_OBSTACLES, self.goal_radius)
