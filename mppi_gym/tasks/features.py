"""RL feature maps of a task, written once in ``jax.numpy``: the observation re-expressed
relative to the robot, for the RL baselines' policies (SB3 in NumPy, Brax on MJX).

An MLP learns slowly from absolute coordinates (where the robot, the goal and five obstacles
are on the map, or joint angles for an arm whose hand position it must learn to compute). A
feature map turns one observation into what the policy sees: the goal and each obstacle
relative to the robot (or to the end effector), obstacles sorted by distance. It reads the
observation and a few arrays of the robot's kinematics at the observation's state (the task's
own model, as MPPI uses it).

A task offers its maps through :attr:`Task.feature_maps` (their names) and
:meth:`Task.rl_features` (one :class:`RLFeatures` per name). The map itself, ``compute``, is
pure ``jax.numpy`` on the observation and those arrays; each side gathers the arrays from its
own data: ``inputs`` from MuJoCo C (``mujoco.MjData``, for SB3, whose feature map calls the
jitted ``compute`` in float64 (:func:`in_float64`) and converts the result with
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

__all__ = ["FEATURE_MAP_NAMES", "ArmGaps", "RLFeatures", "in_float64", "no_inputs",
           "obstacle_features", "split"]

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
