"""Edits of compiled MjModels that keep them consistent: scene edits (moved and resized
geoms, with the bounds collision detection reads), planner options and solver caps.

Engines apply :data:`~mppi_gym.engines.base.FieldEdits` to every variant with
:func:`apply_edits`; the world applies the same edits to its own model, and a task can use
:func:`apply_edits` (and the undo it returns) to try a layout on a model safely.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from mppi_gym.engines.base import FieldEdits

__all__ = ["apply_edits", "apply_options", "copies_with_solver_iterations",
           "primitive_geom_edits"]


def primitive_geom_edits(
    model: mujoco.MjModel, names: list[str], pos: np.ndarray, size: np.ndarray
) -> FieldEdits:
    """Edits that move and resize primitive geoms, with the bounds the broadphase reads.

    Args:
        names: n geom names (sphere, capsule, cylinder, ellipsoid or box).
        pos: (n, 3) positions in the parent body's frame.
        size: (n, 3) MuJoCo sizes (sphere: radius; capsule, cylinder: radius, half-length;
            ellipsoid, box: half-sizes); unused entries are ignored.

    Returns:
        geom_pos, geom_size, geom_rbound and geom_aabb edits: a bounding radius or box left at
        the compiled size would make the broadphase skip or miss contacts with the new shape.

    Raises:
        ValueError: a position or a used size that is not finite or beyond ``limit_m``, a size
            that is not positive, or a geom that is missing or not primitive.
    """
    # 1000 km: far beyond any robot scene, yet small enough that the squares and products of
    # sizes and distances in MuJoCo's collision code keep sub-millimetre precision in float64.
    # Far larger finite values make MuJoCo end the process (1e300: "mju_makeFrame: xaxis of
    # contact frame undefined"), so they must be refused here, before MuJoCo sees them.
    limit_m = 1e6
    pos, size = np.asarray(pos, dtype=float), np.asarray(size, dtype=float)
    if pos.shape != (len(names), 3) or size.shape != (len(names), 3):
        raise ValueError(f"pos and size must be ({len(names)}, 3), got {pos.shape}, {size.shape}")
    for name, p in zip(names, pos, strict=True):
        if not np.all(np.abs(p) <= limit_m):  # False for NaN as well
            raise ValueError(f"geom {name!r}: position {p.tolist()} is not finite or beyond "
                             f"{limit_m:g} m; pass a finite position within {limit_m:g} m of "
                             "the parent body's origin (in a scene observation: fix its "
                             "obstacle entries)")
    ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names])
    if np.any(ids < 0):
        missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
        raise ValueError(f"the model has no geom named {missing}")
    g = mujoco.mjtGeom
    half = np.zeros((len(names), 3))
    rbound = np.zeros(len(names))
    used = {g.mjGEOM_SPHERE: 1, g.mjGEOM_CAPSULE: 2, g.mjGEOM_CYLINDER: 2, g.mjGEOM_BOX: 3,
            g.mjGEOM_ELLIPSOID: 3}  # how many of the three size entries each type reads
    for row, (geom, s) in enumerate(zip(ids, size, strict=True)):
        kind = g(int(model.geom_type[geom]))
        if kind in used and not np.all((s[:used[kind]] > 0) & (s[:used[kind]] <= limit_m)):
            raise ValueError(f"geom {names[row]!r} ({kind.name}): sizes must be > 0 and <= "
                             f"{limit_m:g} m, got {s[:used[kind]].tolist()}; pass finite "
                             "positive sizes (in a scene observation: fix its obstacle entries)")
        if kind == g.mjGEOM_SPHERE:
            half[row], rbound[row] = s[0], s[0]
        elif kind == g.mjGEOM_CAPSULE:
            half[row], rbound[row] = (s[0], s[0], s[0] + s[1]), s[0] + s[1]
        elif kind == g.mjGEOM_CYLINDER:
            half[row], rbound[row] = (s[0], s[0], s[1]), np.hypot(s[0], s[1])
        elif kind in (g.mjGEOM_BOX, g.mjGEOM_ELLIPSOID):
            half[row] = s
            rbound[row] = np.linalg.norm(s) if kind == g.mjGEOM_BOX else s.max()
        else:
            raise ValueError(f"geom {names[row]!r} is a {g(kind).name}; only primitive geoms "
                             "can be resized by a scene edit")
    aabb = np.column_stack([np.zeros((len(names), 3)), half])
    return {"geom_pos": (ids, pos), "geom_size": (ids, size), "geom_rbound": (ids, rbound),
            "geom_aabb": (ids, aabb)}


def apply_options(model: mujoco.MjModel, options: Mapping[str, Any]) -> None:
    """Write ``options`` (MjOption fields, e.g. solver iterations) into ``model.opt``.

    Planner copies may trade accuracy for speed (fewer solver iterations) where the world keeps
    MuJoCo's defaults; every engine reads these fields from the model it is given.
    """
    for name, value in options.items():
        if not hasattr(model.opt, name) or name.startswith("_"):
            raise ValueError(f"planner option {name!r} is not a field of mujoco.MjOption "
                             "(e.g. iterations, ls_iterations, tolerance, noslip_iterations)")
        setattr(model.opt, name, value)


# The compiler marks objects whose frame coincides with their body's ("sameframe") and then
# skips their local offset in forward kinematics; an edited offset must clear that mark.
_SAMEFRAME = {"geom_pos": "geom_sameframe", "geom_quat": "geom_sameframe",
              "site_pos": "site_sameframe", "site_quat": "site_sameframe"}


# Fields that place or size a geom. MuJoCo's midphase prunes geom pairs with bounding-volume
# trees built at compile time from the compiled placements: after an edit of these, a geom moved
# or grown into another goes unseen (no contact, no warning), so edits of them turn it off.
_GEOM_PLACEMENT = frozenset({"geom_pos", "geom_quat", "geom_size", "geom_rbound", "geom_aabb"})


# The broadphase bounds of a geom's shape, compiled from its size (``primitive_geom_edits``).
_GEOM_BOUNDS = ("geom_rbound", "geom_aabb")


def apply_edits(model: mujoco.MjModel, edits: FieldEdits) -> Callable[[], None]:
    """Write ``edits`` into one MjModel in place, checking field names; returns ``undo``, a
    function that puts back every field (and flag) this call wrote.

    This is how a task tries a layout safely: edit a copy (``model.__copy__()``) and look at
    it, or edit the model itself and ``undo()`` (e.g. in :meth:`Task.sample_episode`; the
    world hands that method its model without the previous episode's edits).

    - An edit that moves or resizes geoms also disables MuJoCo's midphase
      (``mjDSBL_MIDPHASE``) in ``model``, whose bounding-volume trees still hold the compiled
      placements and would hide the edited geoms' contacts.
    - An edit of ``geom_size`` without ``geom_rbound`` / ``geom_aabb`` also writes those from
      the new sizes (as :func:`primitive_geom_edits` computes them): MuJoCo C's broadphase
      reads them, so with the compiled bounds it would miss contacts of a grown geom that
      MJX (which reads the size) finds. Planes keep theirs (unbounded); a mesh, height field
      or SDF geom cannot be resized this way (its shape is not its size).

    Raises:
        ValueError: a field MjModel does not have, values of the wrong shape, or a geom_size
            edit of a geom that is not a primitive (or has no name); ``model`` is then left
            as it was.
    """
    for field in edits:
        if not hasattr(model, field):
            raise ValueError(f"MjModel has no field {field!r}; see mujoco.MjModel for the names")
    written = set(edits) | {_SAMEFRAME[f] for f in edits if f in _SAMEFRAME}
    if "geom_size" in edits:
        written |= set(_GEOM_BOUNDS)
    saved = {field: getattr(model, field).copy() for field in written}
    flags = int(model.opt.disableflags)

    def undo() -> None:
        for field, values in saved.items():
            getattr(model, field)[:] = values
        model.opt.disableflags = flags

    try:
        for field, (index, values) in edits.items():
            index = np.asarray(index)
            try:
                getattr(model, field)[index] = np.asarray(values)
            except (ValueError, IndexError) as err:
                raise ValueError(f"edit of {field}: cannot write values of shape "
                                 f"{np.shape(values)} at indices {index.tolist()}: {err}"
                                 ) from None
            if field in _SAMEFRAME:
                getattr(model, _SAMEFRAME[field])[index] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
            if field in _GEOM_PLACEMENT:
                model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
        if "geom_size" in edits:
            _refresh_geom_bounds(model, edits["geom_size"][0],
                                 [f for f in _GEOM_BOUNDS if f not in edits])
    except Exception:
        undo()
        raise
    return undo


def _refresh_geom_bounds(model: mujoco.MjModel, index: Any, fields: Sequence[str]) -> None:
    """Write ``fields`` (of geom_rbound, geom_aabb) of the geoms at ``index`` from their current
    geom_size and geom_pos, by :func:`primitive_geom_edits`'s rules (planes are skipped)."""
    if not fields:
        return
    ids = np.unique(np.arange(model.ngeom)[np.asarray(index)].ravel())
    ids = ids[model.geom_type[ids] != mujoco.mjtGeom.mjGEOM_PLANE]
    names = [model.geom(int(i)).name for i in ids]
    unnamed = [int(i) for i, name in zip(ids, names, strict=True) if not name]
    if unnamed:
        raise ValueError(f"geom_size edit of unnamed geoms {unnamed}: name them, or pass their "
                         "geom_rbound and geom_aabb in the same edits")
    if not names:
        return
    bounds = primitive_geom_edits(model, names, model.geom_pos[ids], model.geom_size[ids])
    for field in fields:
        getattr(model, field)[ids] = bounds[field][1]


def copies_with_solver_iterations(variants: Sequence[mujoco.MjModel], iterations: int | None,
                                  ls_iterations: int | None) -> list[mujoco.MjModel]:
    """Copies of ``variants`` for an engine to own, with the solver (line-search) iteration
    counts it was asked for written into ``opt`` (None keeps the model's own)."""
    options = {name: int(value) for name, value in
               (("iterations", iterations), ("ls_iterations", ls_iterations))
               if value is not None}
    copies = [m.__copy__() for m in variants]
    for m in copies:
        apply_options(m, options)
    return copies
