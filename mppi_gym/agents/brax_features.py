"""The JAX twins of :mod:`mppi_gym.agents.sb3_features`' maps, and the robot's gaps to sphere
obstacles, for :class:`~mppi_gym.agents.brax_env.TaskBraxEnv` on MJX data.

Each map gives the same numbers as its NumPy version on the Gymnasium observation of the same
state (``tests/test_brax_shaped.py`` checks them step by step), so a policy trained on MJX acts
on ``feature_map(obs)`` in the Gymnasium world.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

__all__ = ["JAX_FEATURES", "ArmGaps", "FeatureFn"]


def _obstacle_features(centres: jax.Array, radii: jax.Array, point: jax.Array) -> jax.Array:
    """Per obstacle, nearest surface first: centre - point and the gap to the surface."""
    rel = centres - point
    gap = jnp.linalg.norm(rel, axis=1) - radii
    order = jnp.argsort(gap, stable=True)
    return jnp.column_stack([rel[order], gap[order]]).ravel()


def _split(task: Any, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    a = task.nq
    b, c = a + task.nv, a + task.nv + task.goal_dim
    return obs[:a], obs[a:b], obs[b:c], obs[c:]


class ArmGaps:
    """Each sphere obstacle's gap to a robot's collision geoms (capsules and boxes), in JAX:
    the distance ``mj_geomDistance`` gives the NumPy side (the ``reach_links`` features and the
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
        geom placements of ``data``, and (n, 3) the robot's nearest surface point (where a
        gap reaches ``far``: the gap ``far`` and no point, NaN)."""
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
        nearest = jnp.argmin(gap, axis=1)  # the first of equals, as the NumPy loop keeps
        best = jnp.take_along_axis(gap, nearest[:, None], 1)[:, 0]
        where = jnp.take_along_axis(point, nearest[:, None, None], 1)[:, 0]
        reached = best < self.far
        return jnp.where(reached, best, self.far), jnp.where(reached[:, None], where, jnp.nan)


# The JAX twins of sb3_features.FEATURE_MAPS: name -> a builder(task, model) of
# features(obs, kin), kin the MJX data after kinematics at the observation's qpos (the hand
# and the robot's geoms; None for a map that needs none), and whether it needs kin.
FeatureFn = Callable[[jax.Array, Any], jax.Array]


def _point_nav_features(task: Any, model: mujoco.MjModel) -> FeatureFn:
    def features(obs: jax.Array, kin: Any) -> jax.Array:
        qpos, qvel, goal, scene = _split(task, obs)
        robot = qpos[:2]
        to_goal = goal - robot
        obstacles = scene.reshape(-1, 3)
        return jnp.concatenate([to_goal, jnp.linalg.norm(to_goal)[None], qvel[:2],
                                _obstacle_features(obstacles[:, :2], obstacles[:, 2], robot)])

    return features


def _reach_features(task: Any, model: mujoco.MjModel, links: bool = False) -> FeatureFn:
    from mppi_gym.tasks.panda_reach import EE_SITE

    hand_site = model.site(EE_SITE).id
    # sb3_features' cap for reach_links
    gaps = ArmGaps(model, task.arm_geoms(model), far=2.0) if links else None

    def features(obs: jax.Array, kin: Any) -> jax.Array:
        qpos, qvel, goal, scene = _split(task, obs)
        hand = kin.site_xpos[hand_site]
        to_goal = goal - hand
        obstacles = scene.reshape(-1, 4)
        centres, radii = obstacles[:, :3], obstacles[:, 3]
        head = [qpos, qvel, to_goal, jnp.linalg.norm(to_goal)[None], hand]
        if gaps is None:
            return jnp.concatenate([*head, _obstacle_features(centres, radii, hand)])
        arm_gap, point = gaps(kin, centres, radii)
        point = jnp.where(jnp.isnan(point), hand, point)  # none within reach: the hand
        to_hand = centres - hand
        table = jnp.column_stack([to_hand, jnp.linalg.norm(to_hand, axis=1) - radii, arm_gap,
                                  centres - point])
        order = jnp.argsort(arm_gap, stable=True)
        return jnp.concatenate([*head, table[order].ravel()])

    return features


def _reach_links_features(task: Any, model: mujoco.MjModel) -> FeatureFn:
    return _reach_features(task, model, links=True)


JAX_FEATURES: dict[str, tuple[Callable[[Any, mujoco.MjModel], FeatureFn], bool]] = {
    "point_nav": (_point_nav_features, False),
    "reach": (_reach_features, True),
    "reach_links": (_reach_links_features, True),
}
