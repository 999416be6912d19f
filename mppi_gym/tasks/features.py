"""RL feature maps of a task, written once in ``jax.numpy``: the observation re-expressed
relative to the robot, for the RL baselines' policies (SB3 in NumPy, Brax on MJX).

An MLP learns slowly from absolute coordinates (where the robot, the goal and five obstacles
are on the map, or joint angles for an arm whose hand position it must learn to compute). A
feature map turns one observation into what the policy sees: the goal and each obstacle
relative to the robot (or to the end effector), obstacles sorted by distance. It reads the
observation and a few arrays of the robot's kinematics at the observation's state (the task's
own model, as MPPI uses it).

A task offers its maps through :attr:`Task.feature_maps` (their names) and
:meth:`Task.rl_features` (one :class:`RLFeatures` per name); a map lives in its task's module,
or here where several tasks share it (:func:`mobile_push_features`). The map itself,
``compute``, is pure ``jax.numpy`` on the observation and those arrays; each side gathers the
arrays from its own data: ``inputs`` from MuJoCo C (``mujoco.MjData``, for SB3, whose feature
map calls the jitted ``compute`` in float64 (:func:`in_float64`) and converts the result with
``np.asarray``), ``mjx_inputs`` from MJX data (for Brax, float32). So both give the same
numbers, to float32 precision, and the NumPy side those of float64 arithmetic.

A map's constants belong in NumPy arrays (float64), not ``jnp`` ones made when the map is
built (float32 unless JAX's x64 is on), so that the float64 call keeps their precision.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.tasks.costs import box_distance

__all__ = ["FEATURE_MAP_NAMES", "ArmGaps", "RLFeatures", "in_float64", "mobile_push_features",
           "no_inputs", "obstacle_features", "split"]

# The feature maps of the package's tasks (each task lists its own in Task.feature_maps).
FEATURE_MAP_NAMES = ("point_nav", "reach", "reach_links", "push", "mobile_push")

Arrays = Mapping[str, Any]


@dataclasses.dataclass(frozen=True)
class RLFeatures:
    """One feature map of a task.

    Attributes:
        name: the map's name (recorded in a checkpoint), one of the task's ``feature_maps``.
        dim: the feature size.
        compute: ``(obs (obs_dim,), arrays) -> features (dim,)``, pure ``jax.numpy``.
        inputs: ``obs (obs_dim,) float64 -> arrays`` (name -> NumPy array) that ``compute``
            reads beyond the observation, from MuJoCo C at the observation's state (``{}``
            for a map of the observation alone).
        mjx_inputs: ``(mjx data, obs) -> arrays``, the same arrays from MJX data (after
            ``mjx.kinematics`` where ``kinematics``); None where the map has no MJX version.
        kinematics: whether ``mjx_inputs`` reads the kinematics of the observation's qpos.
    """

    name: str
    dim: int
    compute: Callable[[jax.Array, Arrays], jax.Array]
    inputs: Callable[[np.ndarray], Arrays]
    mjx_inputs: Callable[[Any, jax.Array], Arrays] | None = None
    kinematics: bool = False


def in_float64(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` of a (jitted) ``jax.numpy`` function in float64, as NumPy
    arrays: JAX's x64 is switched on for this call only (``jax.enable_x64``, a thread-local
    setting), so a NumPy caller (SB3's features, the Gymnasium world's shaped reward) gets the
    precision of the NumPy code the function replaces, while MJX callers stay in float32."""
    with jax.enable_x64(True):
        return jax.tree.map(np.asarray, fn(*args, **kwargs))


def no_inputs(obs: np.ndarray) -> Arrays:
    """The ``inputs`` of a map of the observation alone."""
    return {}


def obstacle_features(centres: jax.Array, radii: jax.Array, point: jax.Array) -> jax.Array:
    """Per obstacle, nearest surface first: centre - point and the gap to the surface.

    Args:
        centres: (n, d) obstacle centres; radii: (n,); point: (d,).

    Returns:
        (n * (d + 1),) the rows [centre - point (d), gap (1)], nearest first (stable).
    """
    rel = centres - point
    gap = jnp.linalg.norm(rel, axis=1) - radii
    order = jnp.argsort(gap, stable=True)
    return jnp.column_stack([rel[order], gap[order]]).ravel()


class ArmGaps:
    """Each sphere obstacle's gap to a robot's collision geoms (capsules and boxes), in JAX:
    the distance ``mj_geomDistance`` gives on MuJoCo C (the ``reach_links`` features and the
    clearance term of the shaped reward), and the nearest point on the robot's surface.

    Args:
        model: the task's model.
        arm: the robot's collision geoms (e.g. ``PandaReachTask.arm_geoms(model)``).
        far: gaps are capped at this [m] (as ``mj_geomDistance``'s ``distmax``).
    """

    def __init__(self, model: mujoco.MjModel, arm: list[int], far: float) -> None:
        kinds = {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_BOX)}
        other = [g for g in arm if int(model.geom_type[g]) not in kinds]
        if other:
            raise ValueError(f"the robot's collision geoms {other} are neither capsules nor "
                             "boxes, which the JAX gaps cover")
        self.arm = np.array(arm)
        self.is_box = jnp.asarray(model.geom_type[arm] == mujoco.mjtGeom.mjGEOM_BOX)
        self.size = jnp.asarray(model.geom_size[arm])
        self.far = float(far)

    def __call__(self, data: Any, centres: jax.Array, radii: jax.Array
                 ) -> tuple[jax.Array, jax.Array]:
        """(n,) gaps [m] of the spheres ``centres`` (n, 3), ``radii`` (n,) to the robot at the
        geom placements of ``data`` (MJX), and (n, 3) the robot's nearest surface point (where
        a gap reaches ``far``: the gap ``far`` and no point, NaN)."""
        pos = data.geom_xpos[self.arm]  # (A, 3)
        rot = data.geom_xmat[self.arm].reshape(-1, 3, 3)  # (A, 3, 3), columns: the geom's axes
        rel = centres[:, None, :] - pos[None]  # (n, A, 3)
        # Capsules: the nearest point of the axis segment, then the surface towards the centre.
        axis, half, r = rot[:, :, 2], self.size[:, 1], self.size[:, 0]
        t = jnp.clip(jnp.sum(rel * axis[None], -1), -half, half)  # (n, A)
        core = pos[None] + t[..., None] * axis[None]
        to_centre = centres[:, None, :] - core
        dist = jnp.linalg.norm(to_centre, axis=-1)
        capsule_gap = dist - r[None]
        capsule_point = core + r[None, :, None] * to_centre / jnp.maximum(dist, 1e-12)[..., None]
        # Boxes: the nearest point of the box in its frame (a centre inside: the nearest face).
        local = jnp.einsum("aji,naj->nai", rot, rel)
        clipped = jnp.clip(local, -self.size[None], self.size[None])
        outside = jnp.linalg.norm(local - clipped, axis=-1)
        depth = jnp.min(self.size[None] - jnp.abs(local), axis=-1)
        box_gap = jnp.where(outside > 0, outside, -depth)
        box_point = pos[None] + jnp.einsum("aij,naj->nai", rot, clipped)
        gap = jnp.where(self.is_box[None], box_gap, capsule_gap) - radii[:, None]
        point = jnp.where(self.is_box[None, :, None], box_point, capsule_point)
        nearest = jnp.argmin(gap, axis=1)  # the first of equals, as a loop over geoms keeps
        best = jnp.take_along_axis(gap, nearest[:, None], 1)[:, 0]
        where = jnp.take_along_axis(point, nearest[:, None, None], 1)[:, 0]
        reached = best < self.far
        return jnp.where(reached, best, self.far), jnp.where(reached[:, None], where, jnp.nan)


def split(task: Any, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """``obs`` (obs_dim,) of ``task`` as (qpos, qvel, goal, scene), traceable (the ``jnp``
    twin of :meth:`Task.split_obs`)."""
    a = task.nq
    b, c = a + task.nv, a + task.nv + task.goal_dim
    return obs[:a], obs[a:b], obs[b:c], obs[c:]

def mobile_push_features(task: Any) -> RLFeatures:
    """The ``mobile_push`` map of a :class:`~mppi_gym.tasks.MobilePushTask` (OmniPushBox,
    OmniPushSphere, DiffDrivePushBox), (14 + 4 n,), n the task's obstacles: in the robot's
    frame (its heading), object - robot (2) and its length, goal - object (2) and its length,
    sin and cos of the object's yaw error times its symmetry (2; 0 and 1 for a round object),
    the robot's velocity (2) and yaw rate, the object's velocity (2) and yaw rate, and per
    obstacle, nearest to the object first: centre - robot (2), the gap between it and the
    circle around the object, and around the robot (n x 4). The poses and velocities from the
    model's kinematics at the observation's state (MuJoCo C only: no MJX version).
    """
    model = task.spec().compile()
    data = mujoco.MjData(model)
    robot_body = int(model.site_bodyid[model.site("robot/center").id])
    centre_site, obj = model.site("robot/center").id, model.body("object").id
    centres = np.array([ob.pos for ob in task.obstacles], dtype=float)
    halves = np.array([ob.half[:2] for ob in task.obstacles], dtype=float)
    obj_radius = (float(np.hypot(task.obj_size[0], task.obj_size[1])) if task.obj == "box"
                  else float(task.obj_size[0]))
    symmetry, robot_radius = task.symmetry, float(task.robot_radius)
    robot_v, obj_v = np.zeros(6), np.zeros(6)

    def inputs(obs: np.ndarray) -> dict[str, np.ndarray]:
        parts = task.split_obs(obs)
        data.qpos[:], data.qvel[:] = parts.qpos, parts.qvel
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_comVel(model, data)
        body = mujoco.mjtObj.mjOBJ_BODY
        mujoco.mj_objectVelocity(model, data, body, robot_body, robot_v, 0)
        mujoco.mj_objectVelocity(model, data, body, obj, obj_v, 0)
        return {"robot": data.site_xpos[centre_site][:2].copy(),
                "heading": data.xmat[robot_body].reshape(3, 3)[:2, 0].copy(),
                "object": data.xpos[obj][:2].copy(),
                "xaxis": data.xmat[obj].reshape(3, 3)[:, 0].copy(),
                "robot_velocity": robot_v.copy(), "object_velocity": obj_v.copy()}

    def gaps(point: jax.Array, radius: float) -> jax.Array:
        # a box's signed distance, as the cost's
        # (converted as traced: float64 under in_float64)
        return box_distance(point, jnp.asarray(centres), jnp.asarray(halves)) - radius

    def compute(obs: jax.Array, arrays: Mapping[str, Any]) -> jax.Array:
        goal = split(task, obs)[2]
        robot, xy = jnp.asarray(arrays["robot"]), jnp.asarray(arrays["object"])
        heading = jnp.asarray(arrays["heading"])
        c, s = heading / jnp.linalg.norm(heading)
        to_robot_frame = jnp.array([[c, s], [-s, c]])  # rotates world xy by -heading
        xaxis = jnp.asarray(arrays["xaxis"])
        to_obj, to_goal = xy - robot, goal[:2] - xy
        n = max(symmetry, 1)
        dyaw = n * (jnp.arctan2(xaxis[1], xaxis[0]) - goal[2])
        yaw = (jnp.stack([jnp.sin(dyaw), jnp.cos(dyaw)]) if symmetry
               else jnp.array([0.0, 1.0]))
        robot_vel, obj_vel = (jnp.asarray(arrays["robot_velocity"]),
                              jnp.asarray(arrays["object_velocity"]))
        obj_gap, robot_gap = gaps(xy, obj_radius), gaps(robot, robot_radius)
        order = jnp.argsort(obj_gap, stable=True)
        table = jnp.column_stack([(centres - robot) @ to_robot_frame.T, obj_gap, robot_gap])
        return jnp.concatenate([to_robot_frame @ to_obj, jnp.linalg.norm(to_obj)[None],
                                to_robot_frame @ to_goal, jnp.linalg.norm(to_goal)[None],
                                yaw, to_robot_frame @ robot_vel[3:5], robot_vel[2:3],
                                to_robot_frame @ obj_vel[3:5], obj_vel[2:3],
                                table[order].ravel()])

    return RLFeatures("mobile_push", 14 + 4 * len(task.obstacles), compute, inputs)
