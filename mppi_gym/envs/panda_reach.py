"""PandaReach-v0: 7-DOF Panda reaching a random goal among five random obstacles.

The paper's benchmark 2 (localPlannerBench, Panda): joint-velocity control at dt = 0.04 s, a
goal for the flange drawn in the workspace and five spheres (radius 0.05-0.12 m) drawn in the
same workspace, as localPlannerBench does, touching neither the arm at its start nor the goal.
As for the point robot, the collision cost is the contact force on the obstacles (MuJoCo
``contact`` sensors).
Success: the end effector within 0.05 m of the goal without ever touching an obstacle.

Observation (37,): qpos (7), qvel (7), goal (x, y, z), obstacles 5 x (x, y, z, radius).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.agents.mppi import MPPIConfig
from mppi_gym.engines.base import FieldEdits, Trajectory, apply_edits, primitive_geom_edits
from mppi_gym.envs.base import Task, TaskEnv, asset_path, contact_normal_force
from mppi_gym.robots import PANDA_HOME, attach_robot, panda_spec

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


@dataclasses.dataclass(frozen=True)
class ReachWeights:
    """Distance of the end effector to the goal (per m), obstacle contact force (per N)."""

    goal: float = 1.0
    collision: float = 10.0


class PandaReachTask(Task):
    """Planner side of PandaReach."""

    model_file = "panda_reach/scene.xml"
    substeps = 2
    goal_dim = 3
    scene_dim = 4 * NUM_OBSTACLES
    Weights = ReachWeights
    # K = 512 and a 0.4 s horizon (T = 10): 100 seeds on two CPU cores reach in 0.75 s on
    # average (K = 128, T = 8: 0.87 s; K = 256, T = 10: 0.85 s; K = 512, T = 8: 0.83 s), with
    # an act time (~50 ms) within the paper's solver time (63 ms).
    default_mppi = MPPIConfig(
        num_samples=512, horizon=10, sigma=2.0, gamma=1.0, beta=1.0, eta_min=2.0,
        eta_max=5.0, noise="halton", knots=3, num_variants=1,
    )
    goal_radius = 0.05
    # Velocity servos 3x stiffer than the model's default (which never saturates torque):
    # reaching has no contact to be compliant in, and a stiff servo follows the plan at once.
    servo_gains: tuple[float, ...] | None = (60.0, 60.0, 60.0, 60.0, 7.0, 7.0, 7.0)
    # The base link has no joint: fused into the world it is one GPU kernel level fewer.
    planner_compiler: ClassVar[Mapping[str, Any]] = {"fusestatic": True}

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


class PandaReachEnv(TaskEnv):
    """Gymnasium world of PandaReach; ``info`` has the paper's benchmark metrics."""

    task_class = PandaReachTask
    default_camera_config: ClassVar[dict[str, Any]] = {
        "distance": 2.2, "elevation": -25.0, "azimuth": 150.0,
        "lookat": np.array([0.4, 0.0, 0.4])}

    def __init__(self, radius_range: tuple[float, float] = (0.05, 0.12),
                 goal_clearance: float = 0.1, **kwargs: Any) -> None:
        if not 0 < radius_range[0] <= radius_range[1]:
            raise ValueError(f"radius_range must satisfy 0 < low <= high, got {radius_range}")
        self.radius_range = (float(radius_range[0]), float(radius_range[1]))
        self.goal_clearance = float(goal_clearance)
        super().__init__(**kwargs)
        self._ee = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "panda/ee")
        self._obstacle_ids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM,
                                                f"obstacle{i}") for i in range(NUM_OBSTACLES)]
        m = self.model
        self._arm_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0
                           and (m.geom_contype[g] or m.geom_conaffinity[g])]
        # IK restarts of the reachability check: home, then fixed draws over the joint ranges
        # (their own generator: the episode's random stream must not depend on them).
        fixed = np.random.default_rng(0).uniform(m.jnt_range[:7, 0], m.jnt_range[:7, 1],
                                                 (23, 7))
        self._ik_starts = np.vstack([PANDA_HOME, fixed])

    def _start_ee(self, qpos: np.ndarray) -> np.ndarray:
        data = mujoco.MjData(self.model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, data)
        return data.site_xpos[self._ee].copy()

    def _layout(self, scene: np.ndarray) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """A copy of the world's model with the obstacles of ``scene``, and data for it."""
        model = self.model.__copy__()
        apply_edits(model, self.task.scene_edits(model, scene))
        return model, mujoco.MjData(model)

    def _obstacle_contacts(self, layout: tuple[mujoco.MjModel, mujoco.MjData],
                           qpos: np.ndarray) -> int:
        """Contacts of the arm at ``qpos`` with the obstacles of ``layout``."""
        model, data = layout
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        obstacles = set(self._obstacle_ids)
        return sum(int(c.geom1 in obstacles or c.geom2 in obstacles)
                   for c in data.contact[: data.ncon])

    def _goal_is_reachable(self, layout: tuple[mujoco.MjModel, mujoco.MjData],
                           goal: np.ndarray) -> bool:
        """Whether some arm configuration puts the flange within 0.8 goal radii of ``goal``
        without touching an obstacle (damped least-squares IK from fixed restarts).

        Without this check about one layout in a hundred has no such configuration at all
        (seed 73 of the first sampler: 258 IK solutions, every one inside an obstacle), and
        no planner could succeed there. The restarts are fixed, so the episode's own random
        stream is untouched and every layout that passes is the one drawn before.
        """
        model, data = layout
        low, high = model.jnt_range[:7, 0], model.jnt_range[:7, 1]
        jac = np.zeros((3, model.nv))
        for start in self._ik_starts:
            data.qpos[:7] = start
            for _ in range(100):
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)
                error = goal - data.site_xpos[self._ee]
                if np.linalg.norm(error) < 0.5 * PandaReachTask.goal_radius:
                    break
                mujoco.mj_jacSite(model, data, jac, None, self._ee)
                step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-3 * np.eye(3), error)
                data.qpos[:7] = np.clip(data.qpos[:7] + 0.5 * step[:7], low, high)
            mujoco.mj_kinematics(model, data)
            close = np.linalg.norm(goal - data.site_xpos[self._ee]) < (
                0.8 * PandaReachTask.goal_radius)
            if close and not self._obstacle_contacts(layout, data.qpos.copy()):
                return True
        return False

    def sample_episode(self, rng: np.random.Generator):
        for _ in range(100):
            qpos = PANDA_HOME + rng.uniform(-0.05, 0.05, 7)
            start = self._start_ee(qpos)
            goal = rng.uniform(GOAL_LOW, GOAL_HIGH)
            if np.linalg.norm(goal - start) < MIN_GOAL_DISTANCE:
                continue
            obstacles: list[np.ndarray] = []
            while len(obstacles) < NUM_OBSTACLES:
                r = rng.uniform(*self.radius_range)
                centre = rng.uniform(OBSTACLE_LOW, OBSTACLE_HIGH)
                # The goal must stay reachable: no obstacle within a hand's width of it.
                if np.linalg.norm(centre - goal) < r + self.goal_clearance:
                    continue
                obstacles.append(np.array([*centre, r]))
            scene = np.concatenate(obstacles)
            layout = self._layout(scene)
            # None may touch the arm at the start, and the goal must be reachable without one.
            if (not self._obstacle_contacts(layout, qpos)
                    and self._goal_is_reachable(layout, goal)):
                return qpos, np.zeros(7), goal, scene
        raise RuntimeError("could not draw a start, goal and obstacles that do not touch and "
                           "leave the goal reachable")

    def reset_model(self) -> np.ndarray:
        obs = super().reset_model()
        self.data.mocap_pos[0] = self._goal
        return obs

    def _episode_start(self) -> None:
        self._steps = 0
        self._path_length = 0.0
        self._contact_steps = 0
        self._last_ee = self.data.site_xpos[self._ee].copy()
        self._min_clearance = self._clearance()
        self._time_to_goal = float("nan")

    def _clearance(self) -> float:
        """Smallest distance between the arm and any obstacle [m] (negative: penetration)."""
        best = np.inf
        for geom in self._obstacle_ids:
            for other in self._arm_geoms:
                dist = mujoco.mj_geomDistance(self.model, self.data, geom, other, 1.0, None)
                best = min(best, dist)
        return float(best)

    def episode_metrics(self, action: np.ndarray) -> dict[str, Any]:
        self._steps += 1
        ee = self.data.site_xpos[self._ee].copy()
        self._path_length += float(np.linalg.norm(ee - self._last_ee))
        self._last_ee = ee
        self._min_clearance = min(self._min_clearance, self._clearance())
        touching = any(self.data.sensor(f"contact_obstacle{i}").data[0] > 0
                       for i in range(NUM_OBSTACLES))
        self._contact_steps += int(touching)
        distance = float(np.linalg.norm(ee - self._goal))
        reached = distance < PandaReachTask.goal_radius
        elapsed = self._steps * self.dt
        if reached and np.isnan(self._time_to_goal):
            self._time_to_goal = elapsed
        info = {
            "is_success": bool(reached and self._contact_steps == 0),
            "goal_reached": bool(reached),
            "goal_distance": distance,
            "time": elapsed,
            "path_length": self._path_length,
            "min_clearance": self._min_clearance,
            "contact_count": self._contact_steps,
        }
        if reached:
            info["time_to_goal"] = self._time_to_goal
        return info
