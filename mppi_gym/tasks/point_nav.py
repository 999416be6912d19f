"""PointNav: the paper's 3-DOF holonomic point robot among five random obstacles (benchmark 1).

## Description
A point robot (radius 0.15 m) drives to a goal ``goal_distance`` from its start, in a random
direction, past five cylinders placed at random between them, covering neither.

## Observation (23,)
qpos (3: x, y, yaw), qvel (3), goal (2: x, y), scene (15: obstacles 5 x (x, y, radius)).

## Action (3,)
Velocity commands of x, y and yaw: each in [-1.5, 1.5] (m/s, rad/s).

## Cost (:class:`PointNavWeights`)
Per control step ``w_goal ||p - p_G||`` (w_goal 1 per m, p the robot's xy) plus ``w_collision
sum F_obst`` (w_collision 10 per N), F_obst the contact normal force on each obstacle read by
its MuJoCo ``contact`` sensor, as in the paper. MPPI: K = 256, T = 16, dt = 0.04 s.

## Reward for RL (``gym.make(id, reward="shaped")``, :mod:`mppi_gym.tasks.rewards`)
Per step ``10 (gamma phi(s') - phi(s))`` with ``phi = -`` the robot's distance to the goal [m],
``+10`` on success, ``-2`` on every step touching an obstacle, ``-0.01 mean((a / 1.5)^2)`` (which
also keeps the yaw, which the task ignores, from spinning) and ``-0.05`` per step (the
potential's discount alone would pay a robot for staying far away); ``gamma`` = 0.99 unless
``reward_weights=GoalRewardWeights(gamma=...)`` sets the learner's. A clearance weight
(``GoalRewardWeights(clearance=w, clearance_margin=m)``, off by default) adds ``-w max(0, 1 -
d / m)`` per step, d the robot's gap to the nearest obstacle. RL feature map: ``point_nav``
(:meth:`PointNavTask.rl_features`).

## Success
Within 0.1 m of the goal without ever touching an obstacle; reaching the goal ends the
episode either way (250 control steps at most).

## Options (``gym.make(id, ...)``, :class:`PointNavTask`)
``goal_distance`` (3.5 m), ``radius_range`` (0.2-0.5 m), ``lateral_spread`` (0.8 m: obstacles
lie within it of the start-goal line); ``weights``, ``mppi``, ``randomization``, ``planner``.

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
from mppi_gym.engines.model_edits import primitive_geom_edits
from mppi_gym.settings import MPPIConfig
from mppi_gym.tasks.base import Episode, EpisodeMetrics, Task
from mppi_gym.tasks.checks import positive, positive_range
from mppi_gym.tasks.costs import contact_normal_force
from mppi_gym.tasks.fabrics import FabricsProblem, point_robot_problem
from mppi_gym.tasks.features import RLFeatures, no_inputs, obstacle_features, split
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
OBSTACLE_HALF_HEIGHT = 0.25
ROBOT_RADIUS = 0.15

@dataclasses.dataclass(frozen=True)
class PointNavWeights:
    """Cost weights: distance to the goal (per metre) and obstacle contact force (per newton)."""

    goal: float = 1.0
    collision: float = 10.0


class PointNavTask(Task):
    """PointNav's model, cost, MPPI defaults, episodes and metrics.

    Args:
        goal_distance: start-to-goal distance [m].
        radius_range: obstacle radius range [m].
        lateral_spread: obstacles lie within this distance [m] of the start-goal line.
        **kwargs: ``weights``, ``mppi``, ``randomization``, ``planner`` (see :class:`Task`).
    """

    model_file = "point_nav/point_nav.xml"
    substeps = 1
    goal_dim = 2
    scene_dim = 3 * NUM_OBSTACLES
    Weights = PointNavWeights
    default_mppi = MPPIConfig(
        num_samples=256, horizon=16, sigma=(1.0, 1.0, 0.3), gamma=1.0, beta=1.0,
        eta_min=5.0, eta_max=10.0, noise="halton", knots=4, num_variants=1,
    )
    camera: ClassVar[Mapping[str, Any]] = {"distance": 7.0, "elevation": -60.0,
                                           "lookat": np.array([0.0, 0.0, 0.0])}
    goal_radius = 0.1  # success distance [m]
    default_reward_weights = GoalRewardWeights(progress=10.0, success=10.0, contact=2.0,
                                               effort=0.01, time=0.05)
    feature_maps = ("point_nav",)

    def __init__(self, goal_distance: float = 3.5,
                 radius_range: tuple[float, float] = (0.2, 0.5),
                 lateral_spread: float = 0.8, **kwargs: Any) -> None:
        self.goal_distance = positive("goal_distance", goal_distance)
        self.radius_range = positive_range("radius_range", radius_range)
        self.lateral_spread = positive("lateral_spread", lateral_spread)
        super().__init__(**kwargs)

    def cost_terms(self, traj: Trajectory, controls: jax.Array,
                   goal: jax.Array) -> Mapping[str, jax.Array]:
        w = self.weights
        position = traj.sensor("robot_pos")[..., :2]
        goal_distance = jnp.linalg.norm(position - goal, axis=-1)
        # The robot has no z joint: only the obstacles' normal forces are well defined.
        force = contact_normal_force(traj, CONTACT_SENSORS)
        return {"goal": w.goal * goal_distance, "collision": w.collision * force}

    def scene_edits(self, model: mujoco.MjModel, scene: np.ndarray) -> FieldEdits:
        obstacles = np.asarray(scene, dtype=float).reshape(NUM_OBSTACLES, 3)
        h = np.full(NUM_OBSTACLES, OBSTACLE_HALF_HEIGHT)
        pos = np.column_stack([obstacles[:, :2], h])
        size = np.column_stack([obstacles[:, 2], h, np.zeros(NUM_OBSTACLES)])
        return primitive_geom_edits(model, OBSTACLES, pos, size)

    def sample_episode(self, model: mujoco.MjModel, rng: np.random.Generator) -> Episode:
        angle = rng.uniform(-np.pi, np.pi)
        direction = np.array([np.cos(angle), np.sin(angle)])
        normal = np.array([-direction[1], direction[0]])
        start = np.zeros(2)
        goal = start + self.goal_distance * direction
        obstacles: list[np.ndarray] = []
        tries = 0
        while len(obstacles) < NUM_OBSTACLES:
            tries += 1
            if tries % 10_000 == 0:
                # The first obstacles can leave no room for the rest (big radii, a narrow
                # corridor): start the layout again rather than fail the episode.
                obstacles.clear()
            if tries > 50_000:
                raise RuntimeError("could not place the obstacles; widen lateral_spread or "
                                   "shrink radius_range")
            r = rng.uniform(*self.radius_range)
            along = rng.uniform(0.0, self.goal_distance)
            centre = (start + along * direction
                      + rng.uniform(-self.lateral_spread, self.lateral_spread) * normal)
            # Neither start nor goal may be covered (with room for the robot), and any two
            # obstacles leave a gap the robot fits through.
            keep_clear = r + ROBOT_RADIUS + 0.15
            if min(np.linalg.norm(centre - start), np.linalg.norm(centre - goal)) < keep_clear:
                continue
            if any(np.linalg.norm(centre - o[:2]) < r + o[2] + 2 * ROBOT_RADIUS + 0.1
                   for o in obstacles):
                continue
            obstacles.append(np.array([*centre, r]))
        qpos = np.array([start[0], start[1], 0.0])
        return Episode(qpos, np.zeros(3), goal, np.concatenate(obstacles))

    def show_goal(self, model: mujoco.MjModel, data: mujoco.MjData, goal: np.ndarray) -> None:
        model.site("goal").pos[:2] = goal

    @staticmethod
    def clearance(episode: Episode) -> Callable[[mujoco.MjData], float]:
        """The robot's distance [m] to the nearest obstacle of ``episode`` (negative: inside
        one), from the world's data; shared by the metrics and the shaped reward."""
        obstacles = episode.scene.reshape(NUM_OBSTACLES, 3)

        def clearance(d: mujoco.MjData) -> float:
            gaps = (np.linalg.norm(obstacles[:, :2] - d.qpos[:2], axis=1)
                    - obstacles[:, 2] - ROBOT_RADIUS)
            return float(gaps.min())

        return clearance

    def episode_metrics(self, model: mujoco.MjModel, data: mujoco.MjData,
                        episode: Episode) -> EpisodeMetrics:
        return ObstacleCourseMetrics(data, episode.goal, self.goal_radius,
                                     position=lambda d: d.qpos[:2],
                                     clearance=self.clearance(episode),
                                     contact_sensors=CONTACT_SENSORS)

    def shaped_reward(self, model: mujoco.MjModel, data: mujoco.MjData, episode: Episode,
                      weights: GoalRewardWeights) -> EpisodeReward:
        """The shaped reward of the module docstring: the robot's xy to the goal (with its
        distance to the nearest obstacle for a clearance weight)."""
        return goal_reward(weights, data, lambda d: d.qpos[:2], episode.goal,
                           self.ctrl_low, self.ctrl_high, clearance=self.clearance(episode))

    # ------------------------------------------------------------------ RL and fabrics hooks

    def goal_test(self, model: mujoco.MjModel) -> GoalTest:
        """The robot's xy within :attr:`goal_radius` of the goal; contact: the obstacles'
        sensors. No clearance in JAX."""
        return GoalTest(lambda d: d.qpos[:2], float(self.goal_radius),
                        contact_addresses(model, CONTACT_SENSORS))

    def rl_features(self, name: str) -> RLFeatures:
        """``point_nav`` (20,): goal - robot (2), |goal - robot|, the robot's xy velocity (2),
        and per obstacle, nearest first: centre - robot (2) and the gap to its surface
        (5 x 3); the yaw, which the task ignores, is left out. From the observation alone."""
        if name != "point_nav":
            return super().rl_features(name)

        def compute(obs: jax.Array, arrays: Mapping[str, Any]) -> jax.Array:
            qpos, qvel, goal, scene = split(self, obs)
            robot = qpos[:2]
            to_goal = goal - robot
            obstacles = scene.reshape(-1, 3)
            return jnp.concatenate([to_goal, jnp.linalg.norm(to_goal)[None], qvel[:2],
                                    obstacle_features(obstacles[:, :2], obstacles[:, 2],
                                                      robot)])

        return RLFeatures("point_nav", 5 + 3 * NUM_OBSTACLES, compute, no_inputs,
                          mjx_inputs=lambda data, obs: {})

    def fabrics_problem(self, planner: Mapping[str, str]) -> FabricsProblem:
        """fabrics' ``examples/point_robot_urdf.py``
        (:func:`~mppi_gym.tasks.fabrics.point_robot_problem`); the cylinders are circles in
        the plane."""
        return point_robot_problem(planner, NUM_OBSTACLES, ROBOT_RADIUS, self.goal_radius)
