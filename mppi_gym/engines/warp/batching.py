"""V model variants as one MuJoCo Warp model for K worlds, and edits uploaded into it in place.

A field that differs between variants is stored with a leading dimension V, and MuJoCo Warp's
kernels read row ``world mod V`` of it, so world k uses variant k mod V; every other field is
stored once for all worlds. Which fields differ is found by putting every variant with
``mujoco_warp.put_model`` on Warp's CPU device and comparing the results field by field (so fields
MuJoCo Warp derives from others are compared too). Only fields whose array spec starts with ``*``
may differ: MuJoCo Warp shares the rest (the tree structure, meshes, ...) between all worlds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from typing import Any

import mujoco
import mujoco_warp as mjw
import numpy as np
import warp as wp

from mppi_gym.engines.model_edits import copies_with_solver_iterations
from mppi_gym.engines.warp import _mjw

__all__ = [
    "baked_fields",
    "clear_neutral_flags",
    "engine_copies",
    "put_batched",
    "put_on_cpu",
    "same_baked_fields",
    "upload_in_place",
    "varying_fields",
    "write_static_geom_poses",
]

# Disable flags MuJoCo Warp rejects but whose effect it has anyway: it has no mesh midphase to
# switch off (pruning only, same contacts) and never auto-resets an unstable world. Clearing them
# on the engine's copies lets models written for MuJoCo C run unchanged.
_NEUTRAL_DISABLE = int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE | mujoco.mjtDisableBit.mjDSBL_AUTORESET)

# Fields MuJoCo Warp reads only when sleeping is enabled (mjENBL_SLEEP) and shares between all
# worlds. dof_length follows body sizes, so size randomization changes it; without sleeping,
# variant 0's value is as good as any.
_SLEEP_ONLY_FIELDS = frozenset({"dof_length"})
# Fields MuJoCo Warp reads only in its SDF narrowphase (models with SDF geoms) and shares between
# all worlds. bvh_aabb (the static bounding boxes of each body's geoms) follows geom sizes; with
# no SDF geom, variant 0's value is never read.
_SDF_ONLY_FIELDS = frozenset({"bvh_aabb"})


def engine_copies(variants: Sequence[mujoco.MjModel], iterations: int | None,
                  ls_iterations: int | None) -> list[mujoco.MjModel]:
    """The engine's own copies of ``variants``: its solver iterations (None keeps the model's),
    and the disable flags MuJoCo Warp rejects but acts as if set cleared."""
    copies = copies_with_solver_iterations(variants, iterations, ls_iterations)
    clear_neutral_flags(copies)
    return copies


def clear_neutral_flags(models: Sequence[mujoco.MjModel]) -> None:
    """Clear, in place, the disable flags MuJoCo Warp rejects but acts as if set (an edit that
    moves geoms sets the midphase flag again: see ``engines.model_edits.apply_edits``)."""
    for m in models:
        m.opt.disableflags &= ~_NEUTRAL_DISABLE


def put_on_cpu(variants: Sequence[mujoco.MjModel]) -> list[Any]:
    """``mujoco_warp.put_model`` of every variant on Warp's CPU device, to compare their fields."""
    with wp.ScopedDevice("cpu"):
        return [mjw.put_model(m) for m in variants]


def _fields(obj: Any, prefix: str = "") -> Iterator[tuple[str, Any, Any]]:
    """(dotted path, value, array spec) of each field of a MuJoCo Warp Model, nested ones too."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name, None)
        path = prefix + f.name
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            yield from _fields(value, path + ".")
        else:
            yield path, value, f.type


def _get(model: Any, path: str) -> Any:
    obj = model
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _set(model: Any, path: str, value: Any) -> None:
    *owners, name = path.split(".")
    obj = model
    for part in owners:
        obj = getattr(obj, part)
    setattr(obj, name, value)


def _same(a: Any, b: Any) -> bool:
    """Value equality of two model fields (warp arrays, tuples of them, numpy, scalars)."""
    if isinstance(a, wp.array) or isinstance(b, wp.array):
        if not (isinstance(a, wp.array) and isinstance(b, wp.array)):
            return False
        x, y = a.numpy(), b.numpy()
        return x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True)
    if isinstance(a, tuple | list):
        return (isinstance(b, tuple | list) and len(a) == len(b)
                and all(_same(x, y) for x, y in zip(a, b, strict=True)))
    if callable(a) or a is None:
        return callable(b) or b is None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    return bool(a == b)


def _per_world(spec: Any) -> bool:
    """Whether MuJoCo Warp lets a field of this array spec hold one row per world (``*``)."""
    shape: tuple[Any, ...] = tuple(getattr(spec, "shape", ()))
    return bool(shape) and shape[0] == "*"


def varying_fields(cpu_models: Sequence[Any]) -> dict[str, np.ndarray]:
    """Dotted path -> stacked (V, ...) values of the fields that differ between variants.

    Args:
        cpu_models: :func:`put_on_cpu` of the V variants.

    Raises:
        ValueError: a field differs that MuJoCo Warp shares between all worlds (its array spec
            does not start with ``*``), e.g. a structural field such as the kinematic tree.
    """
    out: dict[str, np.ndarray] = {}
    if len(cpu_models) == 1:
        return out
    first = list(_fields(cpu_models[0]))
    others = [list(_fields(h)) for h in cpu_models[1:]]
    sleeping = bool(cpu_models[0].opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP))
    sdf = bool(cpu_models[0].has_sdf_geom)
    for i, (path, value, spec) in enumerate(first):
        if (path in _SLEEP_ONLY_FIELDS and not sleeping) or (path in _SDF_ONLY_FIELDS and not sdf):
            continue
        differs = [j + 1 for j, o in enumerate(others) if not _same(value, o[i][1])]
        if not differs:
            continue
        if not (isinstance(value, wp.array) and _per_world(spec)):
            if path.startswith("mesh_"):
                raise ValueError(
                    f"model variant {differs[0]} differs from variant 0 in MuJoCo Warp field "
                    f"{path!r}: MuJoCo Warp shares mesh geometry between all worlds, so mesh "
                    "sizes cannot be randomized per rollout; leave mesh geoms out of the "
                    "planner's geom_size randomization for the warp engine"
                )
            raise ValueError(
                f"model variant {differs[0]} differs from variant 0 in MuJoCo Warp field "
                f"{path!r}, which is shared by all worlds and cannot vary per world; vary only "
                "parameters such as masses, friction, sizes and positions between variants"
            )
        out[path] = np.stack([_get(h, path).numpy()[0] for h in cpu_models])
    return out


def baked_fields(cpu_model: Any) -> list[tuple[str, Any]]:
    """(path, value) of a model's non-array fields, which the kernels and a captured graph bake
    in (sizes, flags, options): a change to one of them needs a new model and a new capture."""
    return [(path, value) for path, value, _ in _fields(cpu_model)
            if not isinstance(value, wp.array)]


def same_baked_fields(a: list[tuple[str, Any]], b: list[tuple[str, Any]]) -> bool:
    """Whether two :func:`baked_fields` lists are equal."""
    return len(a) == len(b) and all(
        p == q and _same(x, y) for (p, x), (q, y) in zip(a, b, strict=True))


def put_batched(first: mujoco.MjModel, cpu_models: Sequence[Any], device: Any,
                graph_conditional: bool | None) -> Any:
    """The device model of all variants: varying fields (V, ...), the others shared.

    Args:
        first: variant 0, the MjModel put on ``device``.
        cpu_models: :func:`put_on_cpu` of all V variants.
        device: the Warp device.
        graph_conditional: ``opt.graph_conditional`` to set (None: MuJoCo Warp's choice); False
            wherever CUDA lacks conditional graph nodes.
    """
    stacked = varying_fields(cpu_models)
    top_level = {p: len(cpu_models) for p in stacked if "." not in p}
    with wp.ScopedDevice(device):
        model = mjw.put_model(first, batch_sizes=top_level)
        for path, values in stacked.items():
            arr = _get(model, path)
            if arr.shape[0] != values.shape[0]:  # an Option field: put_model gives it one row
                _set(model, path, wp.array(values, dtype=arr.dtype, device=device))
            else:
                arr.assign(values)
    _mjw.mark_batched(model)  # the arrays made here are per-world, as put_model marks its own
    # The overflow bits are set whether or not MuJoCo Warp prints; printing from every world's
    # kernel would flood the console, and the engine raises an error instead.
    model.opt.warn_overflow = 0
    if graph_conditional is not None:
        model.opt.graph_conditional = graph_conditional
    if device.is_cuda and not wp.is_conditional_graph_supported():
        # Without conditional graph nodes (CUDA < 12.4) the solver's convergence loop cannot be
        # captured; it then runs opt.iterations iterations every step.
        model.opt.graph_conditional = False
    return model


def upload_in_place(live: Any, old: Sequence[Any], new: Sequence[Any]) -> bool:
    """Copy the fields that changed from ``old`` to ``new`` into the device model ``live``.

    Args:
        live: the device model (:func:`put_batched`), whose arrays a captured graph reads.
        old, new: :func:`put_on_cpu` of the variants before and after an edit.

    Returns:
        False, having copied nothing, if an edit needs a new model: a field's shape would change,
        a field now differs between variants that was shared, or a shared field now differs.
    """
    old_fields = [list(_fields(h)) for h in old]
    new_fields = [list(_fields(h)) for h in new]
    updates = []
    for i, (path, value, spec) in enumerate(new_fields[0]):
        if not isinstance(value, wp.array):
            continue
        if all(_same(n[i][1], o[i][1]) for n, o in zip(new_fields, old_fields, strict=True)):
            continue
        target = _get(live, path)
        if not _per_world(spec):
            if not all(_same(value, n[i][1]) for n in new_fields[1:]):
                return False  # a shared field now differs: the rebuild says so clearly
            rows = value.numpy()
        else:
            rows = np.stack([n[i][1].numpy()[0] for n in new_fields])  # (V, ...) one per variant
        if _per_world(spec) and target.shape[0] == 1:
            if not all(np.array_equal(r, rows[0]) for r in rows[1:]):
                return False  # the field now differs between variants: needs (V, ...)
            rows = rows[:1]
        if rows.shape[: target.ndim] != target.shape:
            return False
        updates.append((target, rows))
    for target, rows in updates:
        target.assign(np.ascontiguousarray(rows))
    return True


def write_static_geom_poses(data: Any, variants: Sequence[mujoco.MjModel]) -> None:
    """Write world k's geom poses, from variant k mod V, into the device ``data``.

    MuJoCo Warp computes the poses of geoms welded to the world only once, in make_data, from
    the model it is given, and its kinematics never updates them. Without this, every world
    would collide with variant 0's static obstacles, and edits could not move them. Dynamic
    geoms are overwritten by the kinematics of every step, so all rows may go.
    """
    pos, quat = [], []
    for m in variants:
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        pos.append(d.geom_xpos.copy())
        quat.append(d.geom_xquat.copy())  # (ngeom, 4), w first: MuJoCo Warp's order too
    index = np.arange(data.nworld) % len(variants)
    data.geom_xpos.assign(np.stack(pos)[index].astype(np.float32))  # (K, ngeom, 3)
    data.geom_xquat.assign(np.stack(quat)[index].astype(np.float32))  # (K, ngeom, 4)
