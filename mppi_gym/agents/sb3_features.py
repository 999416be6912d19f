"""Policy inputs for RL baselines: the observation re-expressed relative to the robot.

An MLP learns slowly from absolute coordinates (where the robot, the goal and five obstacles
are on the map, or joint angles for an arm whose hand position it must learn to compute). A
feature map turns one observation into what the policy sees: the goal and each obstacle
relative to the robot (or to the end effector), obstacles sorted by distance. It uses nothing
but the observation and, for an arm, the robot's forward kinematics (the task's own model, as
MPPI uses it). A checkpoint records its map's name (:func:`feature_map` rebuilds it for a
world's task), and :class:`~mppi_gym.agents.baselines.SB3Policy` applies it before the
``VecNormalize`` statistics, exactly as in training.

    point_nav   PointNav: goal - robot (2), |goal - robot|, the robot's xy velocity (2), and
                per obstacle, nearest first: centre - robot (2) and the gap to its surface
                (5 x 3); the yaw, which the task ignores, is left out. (20,)
    reach       PandaReach: qpos (7), qvel (7), goal - hand (3), |goal - hand|, hand (3), and
                per obstacle, nearest to the hand first: centre - hand (3) and the gap to its
                surface (5 x 4). (41,)
    reach_links PandaReach with the whole arm in view: ``reach``'s first 21, then per obstacle,
                nearest to the arm first: centre - hand (3), the gap to the hand (1), the
                arm's gap to its surface (1; the nearest of its collision geoms) and centre -
                the arm's nearest point (3) (5 x 8). (61,) Most touches of ``reach`` policies
                are the forearm's and the wrist's (links 5-7), which ``reach`` leaves the
                policy to infer through the kinematics.
    push        PandaPush: the stick tip (3), tip - block (3), goal - block in xy (2) and its
                length, sin and cos of the block's yaw error (2), the stick's axis (3), the arm's
                qpos (7) and qvel (7), the block's velocity (6). (34,)
    mobile_push OmniPushBox, OmniPushSphere, DiffDrivePushBox: in the robot's frame (its
                heading), object - robot (2) and its length, goal - object (2) and its length,
                sin and cos of the object's yaw error times its symmetry (2), the robot's
                velocity (2) and yaw rate, the object's velocity (2) and yaw rate, and per
                obstacle, nearest to the object first: centre - robot (2), the gap between it
                and the circle around the object, and around the robot (2 x 4). (22,)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

__all__ = ["FEATURE_MAPS", "FeatureMap", "FeatureObservation", "feature_map"]


class FeatureMap:
    """``obs (obs_dim,) or (n, obs_dim) -> features (dim,) or (n, dim)`` for one task.

    Args:
        name: the map's name (recorded in a checkpoint).
        obs_dim: the observation size it takes.
        dim: the feature size it gives.
        one: the map of a single observation.
    """

    def __init__(self, name: str, obs_dim: int, dim: int,
                 one: Callable[[np.ndarray], np.ndarray]) -> None:
        self.name, self.obs_dim, self.dim, self._one = name, obs_dim, dim, one

    def __call__(self, obs: Any) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1:] != (self.obs_dim,) or obs.ndim not in (1, 2):
            raise ValueError(f"feature map {self.name!r} takes observations ({self.obs_dim},) "
                             f"or (n, {self.obs_dim}), got {obs.shape}")
        if obs.ndim == 1:
            return self._one(obs)
        return np.stack([self._one(o) for o in obs])


def _obstacles(centres: np.ndarray, radii: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Per obstacle, nearest surface first: centre - point and the gap to the surface."""
    rel = centres - point
    gap = np.linalg.norm(rel, axis=1) - radii
    order = np.argsort(gap, kind="stable")
    return np.column_stack([rel[order], gap[order]]).ravel()


def _point_nav(task: Any) -> FeatureMap:
    def one(obs: np.ndarray) -> np.ndarray:
        parts = task.split_obs(obs)
        robot = parts.qpos[:2]
        goal = parts.goal - robot
        obstacles = parts.scene.reshape(-1, 3)
        return np.concatenate([goal, [np.linalg.norm(goal)], parts.qvel[:2],
                               _obstacles(obstacles[:, :2], obstacles[:, 2], robot)])

    n = task.scene_dim // 3
    return FeatureMap("point_nav", task.obs_dim, 5 + 3 * n, one)


def _reach(task: Any) -> FeatureMap:
    from mppi_gym.tasks.panda_reach import EE_SITE

    model = task.spec().compile()
    data = mujoco.MjData(model)
    ee = model.site(EE_SITE).id

    def one(obs: np.ndarray) -> np.ndarray:
        parts = task.split_obs(obs)
        data.qpos[:] = parts.qpos
        mujoco.mj_kinematics(model, data)
        hand = data.site_xpos[ee].copy()
        goal = parts.goal - hand
        obstacles = parts.scene.reshape(-1, 4)
        return np.concatenate([parts.qpos, parts.qvel, goal, [np.linalg.norm(goal)], hand,
                               _obstacles(obstacles[:, :3], obstacles[:, 3], hand)])

    n = task.scene_dim // 4
    return FeatureMap("reach", task.obs_dim, task.nq + task.nv + 7 + 4 * n, one)


def _reach_links(task: Any) -> FeatureMap:
    from mppi_gym.engines.model_edits import apply_edits
    from mppi_gym.tasks.panda_reach import EE_SITE, OBSTACLES

    model = task.spec().compile()
    data = mujoco.MjData(model)
    ee = model.site(EE_SITE).id
    obstacles_ids = [model.geom(name).id for name in OBSTACLES]
    arm = task.arm_geoms(model)
    # Beyond this gap [m] an obstacle is far for every reach; mj_geomDistance stops there.
    far = 2.0
    fromto = np.zeros(6)

    def one(obs: np.ndarray) -> np.ndarray:
        parts = task.split_obs(obs)
        apply_edits(model, task.scene_edits(model, parts.scene))
        data.qpos[:] = parts.qpos
        mujoco.mj_kinematics(model, data)
        hand = data.site_xpos[ee].copy()
        goal = parts.goal - hand
        obstacles = parts.scene.reshape(-1, 4)
        centres, radii = obstacles[:, :3], obstacles[:, 3]
        rows = []
        for i, geom in enumerate(obstacles_ids):
            gap, nearest = far, hand
            for other in arm:
                d = mujoco.mj_geomDistance(model, data, geom, other, far, fromto)
                if d < gap:
                    # fromto: the obstacle's nearest point, then the arm geom's.
                    gap, nearest = d, fromto[3:].copy()
            to_hand = centres[i] - hand
            rows.append([*to_hand, np.linalg.norm(to_hand) - radii[i], gap,
                         *(centres[i] - nearest)])
        table = np.array(rows)
        order = np.argsort(table[:, 4], kind="stable")
        return np.concatenate([parts.qpos, parts.qvel, goal, [np.linalg.norm(goal)], hand,
                               table[order].ravel()])

    n = task.scene_dim // 4
    return FeatureMap("reach_links", task.obs_dim, task.nq + task.nv + 7 + 8 * n, one)


def _push(task: Any) -> FeatureMap:
    model = task.spec().compile()
    data = mujoco.MjData(model)
    tip_site, block = model.site("panda/ee").id, model.body("object").id
    arm_q = np.array([model.joint(f"panda/joint{i}").qposadr[0] for i in range(1, 8)])
    arm_v = np.array([model.joint(f"panda/joint{i}").dofadr[0] for i in range(1, 8)])
    block_v = int(model.joint("object").dofadr[0])

    def one(obs: np.ndarray) -> np.ndarray:
        parts = task.split_obs(obs)
        data.qpos[:] = parts.qpos
        mujoco.mj_kinematics(model, data)
        tip = data.site_xpos[tip_site].copy()
        centre = data.xpos[block]
        xaxis = data.xmat[block].reshape(3, 3)[:, 0]
        to_goal = parts.goal[:2] - centre[:2]
        dyaw = task.yaw_error(float(np.arctan2(xaxis[1], xaxis[0])), parts.goal)
        return np.concatenate([tip, tip - centre, to_goal, [np.linalg.norm(to_goal)],
                               [np.sin(dyaw), np.cos(dyaw)],
                               data.site_xmat[tip_site].reshape(3, 3)[:, 2],
                               parts.qpos[arm_q], parts.qvel[arm_v],
                               parts.qvel[block_v:block_v + 6]])

    return FeatureMap("push", task.obs_dim, 34, one)


def _mobile_push(task: Any) -> FeatureMap:
    model = task.spec().compile()
    data = mujoco.MjData(model)
    robot_body = int(model.site_bodyid[model.site("robot/center").id])
    centre_site, obj = model.site("robot/center").id, model.body("object").id
    centres = np.array([ob.pos for ob in task.obstacles], dtype=float)
    halves = np.array([ob.half[:2] for ob in task.obstacles], dtype=float)
    obj_radius = (float(np.hypot(*task.obj_size[:2])) if task.obj == "box"
                  else float(task.obj_size[0]))
    velocity = np.zeros(6)

    def gaps(point: np.ndarray, radius: float) -> np.ndarray:
        q = np.abs(point - centres) - halves  # (n, 2); a box's signed distance, as the cost's
        return (np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
                - radius)

    def one(obs: np.ndarray) -> np.ndarray:
        parts = task.split_obs(obs)
        data.qpos[:], data.qvel[:] = parts.qpos, parts.qvel
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_comVel(model, data)
        robot = data.site_xpos[centre_site][:2].copy()
        heading = data.xmat[robot_body].reshape(3, 3)[:2, 0]
        c, s = heading / np.linalg.norm(heading)
        to_robot_frame = np.array([[c, s], [-s, c]])  # rotates a world xy vector by -heading
        xy = data.xpos[obj][:2].copy()
        xaxis = data.xmat[obj].reshape(3, 3)[:, 0]
        to_obj, to_goal = xy - robot, parts.goal[:2] - xy
        n = max(task.symmetry, 1)
        dyaw = n * (float(np.arctan2(xaxis[1], xaxis[0])) - float(parts.goal[2]))
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, robot_body, velocity, 0)
        robot_v, robot_w = to_robot_frame @ velocity[3:5], velocity[2]
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, obj, velocity, 0)
        obj_v, obj_w = to_robot_frame @ velocity[3:5], velocity[2]
        obj_gap, robot_gap = gaps(xy, obj_radius), gaps(robot, task.robot_radius)
        order = np.argsort(obj_gap, kind="stable")
        table = np.column_stack([(centres - robot) @ to_robot_frame.T, obj_gap, robot_gap])
        return np.concatenate([to_robot_frame @ to_obj, [np.linalg.norm(to_obj)],
                               to_robot_frame @ to_goal, [np.linalg.norm(to_goal)],
                               [np.sin(dyaw), np.cos(dyaw)] if task.symmetry else [0.0, 1.0],
                               robot_v, [robot_w], obj_v, [obj_w], table[order].ravel()])

    return FeatureMap("mobile_push", task.obs_dim, 14 + 4 * len(task.obstacles), one)


# name -> (the task classes it is for, its builder)
FEATURE_MAPS: dict[str, tuple[tuple[str, ...], Callable[[Any], FeatureMap]]] = {
    "point_nav": (("PointNavTask",), _point_nav),
    "reach": (("PandaReachTask",), _reach),
    "reach_links": (("PandaReachTask",), _reach_links),
    "push": (("PandaPushTask",), _push),
    "mobile_push": (("OmniPushBoxTask", "OmniPushSphereTask", "DiffDrivePushBoxTask"),
                    _mobile_push),
}


def feature_map(name: str, task: Any) -> FeatureMap:
    """The feature map ``name`` for ``task``; a ValueError for an unknown name or a map of
    another task."""
    if name not in FEATURE_MAPS:
        raise ValueError(f"unknown feature map {name!r}; maps: {', '.join(FEATURE_MAPS)}")
    classes, build = FEATURE_MAPS[name]
    if type(task).__name__ not in classes:
        raise ValueError(f"feature map {name!r} is for {' or '.join(classes)}, not for "
                         f"{type(task).__name__}")
    return build(task)


class FeatureObservation(gym.ObservationWrapper):
    """A world whose observations are ``features(obs)`` (for training behind a map)."""

    def __init__(self, env: gym.Env, features: FeatureMap) -> None:
        super().__init__(env)
        self.features = features
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(features.dim,),
                                                dtype=np.float64)

    def observation(self, observation: Any) -> np.ndarray:
        return self.features(observation)
