"""MuJoCo Warp engine: ``nworld = K`` worlds on one device, the whole horizon as one CUDA graph.

Every rollout is one world of a single MuJoCo Warp ``Data`` with ``nworld = K``. Model variants
(domain randomization) become per-world model fields: a field that differs between variants is
stored with a leading dimension V, and MuJoCo Warp's kernels read row ``world mod V`` of it, so
rollout k uses variant k mod V; every other field is stored once for all worlds.

One call to :meth:`WarpEngine.rollout` is: reset every world, write the start state into every
world, then for each of the T control steps copy that step's controls (K, nu) from a device buffer
into ``ctrl``, take ``substeps`` physics steps and record qpos, qvel and sensordata into (K, T, ...)
device buffers. On a CUDA device this whole sequence is captured once as a CUDA graph and each
call replays it (one launch); on Warp's CPU device the same kernels are launched one by one.

The recorded buffers reach JAX through DLPack without a copy, so the cost runs on the same device.
They are the engine's own buffers: a :class:`~mppi_gym.engines.base.Trajectory` stays valid until
the next ``rollout`` call, which overwrites it (copy it to keep it).

Contact and constraint buffers are sized from the model (every candidate geom pair touching at its
maximum number of contact points at once) and K; after every rollout the overflow flags of all
worlds are read back and an overflow raises :class:`WarpOverflowError`, never wrong physics.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import typing
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.engines.base import (
    Engine,
    FieldEdits,
    State,
    Trajectory,
    apply_edits,
    solver_copies,
)

try:
    import mujoco_warp as mjw
    import warp as wp
    from mujoco_warp._src import types as mjw_types

    from mppi_gym.engines import warp_tree
except ImportError as _err:  # the gpu extra is optional; say how to get it
    raise ImportError(
        "the 'warp' engine needs warp-lang and mujoco-warp, which are not installed "
        f"({_err.name} is missing): pip install 'mppi_gym[gpu]'",
        name=_err.name,
    ) from _err

__all__ = ["BufferUsage", "WarpEngine", "WarpOverflowError", "contact_buffer_sizes"]


class WarpOverflowError(RuntimeError):
    """A rollout needed more contact or constraint memory than the engine allocated."""


@dataclasses.dataclass(frozen=True)
class BufferUsage:
    """Peak use of MuJoCo Warp's contact and constraint buffers during the last rollout.

    Attributes:
        contacts: most contacts present at one physics step, all worlds together.
        collisions: most broadphase candidate pairs at one physics step, all worlds together.
        constraint_rows: most constraint rows (nefc) of one world at one physics step.
        naconmax: contact capacity of all worlds together (nconmax x K).
        njmax: constraint-row capacity of each world.
        overflow: OR of MuJoCo Warp's overflow bits (OverflowType) over all worlds and steps.
        solver_iterations_max: most constraint-solver iterations of one world at one step.
        solver_iterations_mean: solver iterations per world and physics step, on average.

    Overflow covers every physics step; the counts and iterations are sampled at the last
    substep of each control step (the recorded one), which the engine reads in the same kernel
    that records the step.
    """

    contacts: int
    collisions: int
    constraint_rows: int
    naconmax: int
    njmax: int
    overflow: int
    solver_iterations_max: int
    solver_iterations_mean: float


# Overflow bits that mean dropped contacts or constraints, i.e. wrong physics. The solver's
# ITERATIONS / LS_ITERATIONS bits only say that it stopped at opt.iterations, as MuJoCo C does.
_FATAL_OVERFLOW = int(mjw_types.OverflowType.ALL) & ~int(
    mjw_types.OverflowType.ITERATIONS | mjw_types.OverflowType.LS_ITERATIONS
)

# Disable flags MuJoCo Warp rejects but whose effect it has anyway: it has no mesh midphase to
# switch off (pruning only, same contacts) and never auto-resets an unstable world. Clearing them
# on the engine's copies lets models written for MuJoCo C run unchanged.
_NEUTRAL_DISABLE = int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE | mujoco.mjtDisableBit.mjDSBL_AUTORESET)

_G = mujoco.mjtGeom
# Most contact points MuJoCo Warp's narrowphase writes for one geom pair (collision_primitive.py).
_PRIMITIVE_MAXCON: dict[tuple[int, int], int] = {
    (_G.mjGEOM_PLANE, _G.mjGEOM_SPHERE): 1,
    (_G.mjGEOM_PLANE, _G.mjGEOM_CAPSULE): 2,
    (_G.mjGEOM_PLANE, _G.mjGEOM_ELLIPSOID): 1,
    (_G.mjGEOM_PLANE, _G.mjGEOM_CYLINDER): 4,
    (_G.mjGEOM_PLANE, _G.mjGEOM_BOX): 8,
    (_G.mjGEOM_PLANE, _G.mjGEOM_MESH): 4,
    (_G.mjGEOM_SPHERE, _G.mjGEOM_SPHERE): 1,
    (_G.mjGEOM_SPHERE, _G.mjGEOM_CAPSULE): 1,
    (_G.mjGEOM_SPHERE, _G.mjGEOM_CYLINDER): 1,
    (_G.mjGEOM_SPHERE, _G.mjGEOM_BOX): 1,
    (_G.mjGEOM_CAPSULE, _G.mjGEOM_CAPSULE): 2,
    (_G.mjGEOM_CAPSULE, _G.mjGEOM_BOX): 2,
}
# Convex pairs go through GJK/EPA: one point, or a clipped contact polygon with multi-CCD (always
# for box-box). Height fields and SDFs can return up to mjMAXCONPAIR points per pair.
_CCD_MULTI_MAXCON = 8
_UNBOUNDED_TYPES = (_G.mjGEOM_HFIELD, _G.mjGEOM_SDF)


def _pair_maxcon(type1: int, type2: int, multiccd: bool) -> int:
    key = (min(type1, type2), max(type1, type2))
    if key in _PRIMITIVE_MAXCON:
        return _PRIMITIVE_MAXCON[key]
    if type1 in _UNBOUNDED_TYPES or type2 in _UNBOUNDED_TYPES:
        return int(mujoco.mjMAXCONPAIR)
    if multiccd or key == (_G.mjGEOM_BOX, _G.mjGEOM_BOX):
        return _CCD_MULTI_MAXCON
    return 1


def _rows_per_contact(condim: int, elliptic: bool) -> int:
    """Constraint rows of one contact: condim (elliptic cone) or 2 (condim - 1) (pyramidal)."""
    if condim <= 1:
        return 1
    return condim if elliptic else 2 * (condim - 1)


def contact_buffer_sizes(mjm: mujoco.MjModel, warp_model: Any) -> tuple[int, int]:
    """Per-world (nconmax, njmax) that hold every contact and constraint the model can produce.

    nconmax is the sum over the geom pairs MuJoCo Warp collides (after contype/conaffinity,
    parent and exclude filtering) of the most contact points the pair's collider writes; njmax adds
    each such contact's constraint rows to the rows of equality constraints, joint and tendon
    limits (two each: both sides can be active) and friction loss. With primitive geoms these are
    strict bounds, so no rollout can overflow; with meshes, height fields or SDFs they are
    estimates and the overflow check after every rollout stays the guarantee.

    Args:
        mjm: the compiled model (variant 0).
        warp_model: ``mujoco_warp.put_model(mjm)`` (its filtered collision pair list is used).
    """
    opt = mjm.opt
    multiccd = not (opt.disableflags & mujoco.mjtDisableBit.mjDSBL_MULTICCD)
    elliptic = opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    contacts_on = not (
        opt.disableflags
        & (mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    )
    pairs = _as_numpy(warp_model.nxn_geom_pair_filtered).reshape(-1, 2)
    pairid = _as_numpy(warp_model.nxn_pairid_filtered).reshape(-1, 2)
    ncon = 0
    contact_rows = 0
    if contacts_on:
        for (g1, g2), (contact_id, _) in zip(pairs, pairid, strict=True):
            if contact_id < -1:  # only a collision sensor reads this pair: one slot, no contact
                ncon += 1
                continue
            n = _pair_maxcon(int(mjm.geom_type[g1]), int(mjm.geom_type[g2]), multiccd)
            if contact_id >= 0:
                condim = int(mjm.pair_dim[contact_id])
            else:
                condim = int(max(mjm.geom_condim[g1], mjm.geom_condim[g2]))
            ncon += n
            contact_rows += n * _rows_per_contact(condim, elliptic)
    # Flex contacts have no per-pair bound; fall back to MuJoCo Warp's own default then.
    if mjm.nflex > 0:
        ncon = max(ncon, 256)
        contact_rows = max(contact_rows, 4 * ncon)
    eq_rows = {
        mujoco.mjtEq.mjEQ_CONNECT: 3,
        mujoco.mjtEq.mjEQ_WELD: 6,
        mujoco.mjtEq.mjEQ_JOINT: 1,
        mujoco.mjtEq.mjEQ_TENDON: 1,
    }
    rows = contact_rows
    rows += sum(eq_rows.get(int(t), mjm.nflexedge) for t in mjm.eq_type)
    rows += 2 * int(np.count_nonzero(mjm.jnt_limited))
    rows += 2 * int(np.count_nonzero(mjm.tendon_limited))
    rows += int(np.count_nonzero(mjm.dof_frictionloss > 0))
    rows += int(np.count_nonzero(mjm.tendon_frictionloss > 0))
    return max(ncon, 1), max(rows, 1)


def _as_numpy(x: Any) -> np.ndarray:
    return x.numpy() if isinstance(x, wp.array) else np.asarray(x)


# --- model batching ------------------------------------------------------------------------------


def _walk(obj: Any, prefix: str = ""):
    """Yield (path, owner, name, value, spec) for each field of a MuJoCo Warp Model, recursively."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name, None)
        path = prefix + f.name
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            yield from _walk(value, path + ".")
        else:
            yield path, obj, f.name, value, f.type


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


def _is_world_batchable(spec: Any) -> bool:
    shape: tuple[Any, ...] = tuple(getattr(spec, "shape", ()))
    return bool(shape) and shape[0] == "*"


def _host_models(variants: Sequence[mujoco.MjModel]) -> list[Any]:
    """``put_model`` of every variant on Warp's CPU device, to compare and stack their fields."""
    with wp.ScopedDevice("cpu"):
        return [mjw.put_model(m) for m in variants]


# Fields MuJoCo Warp reads only when sleeping is enabled (mjENBL_SLEEP) and shares between all
# worlds. dof_length follows body sizes, so size randomization changes it; without sleeping,
# variant 0's value is as good as any.
_SLEEP_ONLY_FIELDS = frozenset({"dof_length"})


def _batched_fields(hosts: Sequence[Any]) -> dict[str, np.ndarray]:
    """Stacked (V, ...) values of the model fields that differ between variants.

    Raises:
        ValueError: a field differs that MuJoCo Warp shares between all worlds (its array spec
            does not start with ``*``), e.g. a structural field such as the kinematic tree.
    """
    out: dict[str, np.ndarray] = {}
    if len(hosts) == 1:
        return out
    fields0 = list(_walk(hosts[0]))
    others = [list(_walk(h)) for h in hosts[1:]]
    sleeping = bool(hosts[0].opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP))
    for i, (path, _, _, value, spec) in enumerate(fields0):
        if path in _SLEEP_ONLY_FIELDS and not sleeping:
            continue
        differs = [j + 1 for j, o in enumerate(others) if not _same(value, o[i][3])]
        if not differs:
            continue
        if not (isinstance(value, wp.array) and _is_world_batchable(spec)):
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
        out[path] = np.stack([_walk_get(h, path).numpy()[0] for h in hosts])
    return out


def _walk_get(model: Any, path: str) -> Any:
    obj = model
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _walk_set(model: Any, path: str, value: Any) -> None:
    *owners, name = path.split(".")
    obj = model
    for part in owners:
        obj = getattr(obj, part)
    setattr(obj, name, value)


def _statics(host: Any) -> list[tuple[str, Any]]:
    """The non-array fields of a model, which the captured kernels bake in."""
    return [(path, value) for path, _, _, value, _ in _walk(host)
            if not isinstance(value, wp.array)]


# --- kernels -------------------------------------------------------------------------------------


@wp.kernel
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def _set_state_kernel(
    state0: wp.array[float],
    controls: wp.array3d[float],
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    ctrl: wp.array2d[float],
):
    # state0 = [qpos (nq), qvel (nv)]; the first control step's controls go in with it.
    world = wp.tid()
    nq = qpos.shape[1]
    for i in range(nq):
        qpos[world, i] = state0[i]
    for i in range(qvel.shape[1]):
        qvel[world, i] = state0[nq + i]
    for j in range(ctrl.shape[1]):
        ctrl[world, j] = controls[world, 0, j]


@wp.kernel
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def _record_kernel(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    sensordata: wp.array2d[float],
    t: int,
    controls: wp.array3d[float],
    nacon: wp.array[int],
    ncollision: wp.array[int],
    nefc: wp.array[int],
    overflow: wp.array[int],
    solver_niter: wp.array[int],
    qpos_out: wp.array3d[float],
    qvel_out: wp.array3d[float],
    sensordata_out: wp.array3d[float],
    ctrl: wp.array2d[float],
    peak: wp.array[int],
):
    # One launch per control step does all the engine's own work between physics steps (each
    # launch costs a few microseconds however little it does): record step t, track the
    # buffers, and load the controls of step t + 1.
    world = wp.tid()
    for i in range(qpos.shape[1]):
        qpos_out[world, t, i] = qpos[world, i]
    for i in range(qvel.shape[1]):
        qvel_out[world, t, i] = qvel[world, i]
    for i in range(sensordata.shape[1]):
        sensordata_out[world, t, i] = sensordata[world, i]
    if t + 1 < controls.shape[1]:
        for j in range(ctrl.shape[1]):
            ctrl[world, j] = controls[world, t + 1, j]
    # peak = [contacts, collisions, rows of the fullest world, OR of overflow bits, most solver
    # iterations, sum of solver iterations]. The overflow bits stay set until reset_data, so
    # they cover every physics step; the counts are those of the step just taken.
    wp.atomic_max(peak, 2, nefc[world])
    wp.atomic_or(peak, 3, overflow[world])
    wp.atomic_max(peak, 4, solver_niter[world])
    wp.atomic_add(peak, 5, solver_niter[world])
    if world == 0:
        wp.atomic_max(peak, 0, nacon[0])
        wp.atomic_max(peak, 1, ncollision[0])


# --- engine --------------------------------------------------------------------------------------


def _resolve_device(device: Any) -> Any:
    wp.init()
    if device is None:
        return wp.get_device("cuda:0" if wp.get_cuda_device_count() > 0 else "cpu")
    try:
        dev = wp.get_device(device)
    except (RuntimeError, ValueError) as err:
        raise ValueError(
            f"Warp has no device {device!r} (it sees {[str(d) for d in wp.get_devices()]}); "
            "pass device='cpu' or leave device=None to pick CUDA when present"
        ) from err
    return dev


class WarpEngine(Engine):
    """Rolls out K samples as K MuJoCo Warp worlds; the horizon is one CUDA graph.

    Args:
        variants: V compiled models of one size signature; world k uses variant k mod V. They
            are copied: :meth:`set_fields` edits the engine's copies, never the caller's models.
        num_samples: K, the number of worlds.
        horizon: T control steps per rollout.
        substeps: physics steps per control step, the control held for all of them.
        device: a Warp device (``"cuda:0"``, ``"cpu"``, ...); default the first CUDA device,
            else Warp's CPU device (slow, for tests).
        nconmax: contacts per world to allocate (MuJoCo Warp pools nconmax x K for all worlds);
            default :func:`contact_buffer_sizes`. Raise it when :class:`WarpOverflowError` says.
        njmax: constraint rows per world to allocate; default :func:`contact_buffer_sizes`.
        iterations, ls_iterations: constraint-solver (line-search) iterations per physics step
            for the engine's copies; default the models' own ``opt`` values.
        graph_conditional: True runs the solver loop inside the CUDA graph until every world
            has converged (MuJoCo Warp's default, where CUDA supports conditional graph nodes);
            False always runs ``iterations`` iterations. With thousands of worlds one of them
            nearly always needs the most iterations, so a small fixed count is faster than a
            large cap with early exit. Default None: MuJoCo Warp's choice.
        fused_tree: True (default) runs each of the physics step's three backward passes over
            the kinematic tree as one kernel (:mod:`mppi_gym.engines.warp_tree`) instead of one
            per tree level; the same sums. It made the Panda push rollout 7 % faster on an H200
            (benchmarks/NOTES.md). False: MuJoCo Warp's own passes.

    Outputs are float32 JAX arrays on the engine's device, views of the engine's buffers (no
    copy) that the next :meth:`rollout` overwrites. :attr:`usage` tells how full the contact and
    constraint buffers got in the last rollout.
    """

    name = "warp"
    varies_meshes = False

    def __init__(
        self,
        variants: Sequence[mujoco.MjModel],
        num_samples: int,
        horizon: int,
        substeps: int = 1,
        device: Any = None,
        nconmax: int | None = None,
        njmax: int | None = None,
        iterations: int | None = None,
        ls_iterations: int | None = None,
        graph_conditional: bool | None = None,
        fused_tree: bool = True,
    ) -> None:
        super().__init__(variants, num_samples, horizon, substeps)
        for label, value in (("nconmax", nconmax), ("njmax", njmax)):
            if value is not None and (not isinstance(value, int | np.integer) or value < 1):
                raise ValueError(f"{label} must be a positive int or None, got {value!r}")
        if graph_conditional is not None and not isinstance(graph_conditional, bool):
            raise ValueError(f"graph_conditional must be True, False or None, got "
                             f"{graph_conditional!r}")
        if not isinstance(fused_tree, bool):
            raise ValueError(f"fused_tree must be True or False, got {fused_tree!r}")
        if fused_tree:
            warp_tree.check_supported()
        self.fused_tree = fused_tree
        self.device = _resolve_device(device)
        self._graph_conditional = graph_conditional
        self._host_variants = solver_copies(self.variants, iterations, ls_iterations)
        for m in self._host_variants:
            m.opt.disableflags &= ~_NEUTRAL_DISABLE
        self._graph: Any = None
        self._closed = False
        # Sensors do not feed back into the dynamics, so the substeps that are not recorded may
        # skip them, unless sensor or actuator histories (delays) or plugins read every step.
        m0 = self._host_variants[0]
        self._skip_unrecorded_sensors = m0.nhistory == 0 and m0.nplugin == 0
        self.usage: BufferUsage | None = None

        hosts = _host_models(self._host_variants)
        self._hosts = hosts
        self._statics = _statics(hosts[0])
        default_ncon, default_nj = contact_buffer_sizes(self._host_variants[0], hosts[0])
        self.nconmax = int(nconmax) if nconmax is not None else default_ncon
        self.njmax = int(njmax) if njmax is not None else default_nj
        k, t, m = self.num_samples, self.horizon, self.model

        with wp.ScopedDevice(self.device):
            self._wmodel = self._put_batched(hosts)
            self._wdata = mjw.make_data(
                self._host_variants[0], nworld=k, nconmax=self.nconmax, njmax=self.njmax
            )
            self.naconmax = int(self._wdata.naconmax)
            self._write_static_geom_poses()
            self._reset_mask = wp.ones(k, dtype=bool)
            self._state0 = wp.zeros(m.nq + m.nv, dtype=float)
            self._controls = wp.zeros((k, t, m.nu), dtype=float)
            self._qpos_out = wp.zeros((k, t, m.nq), dtype=float)
            self._qvel_out = wp.zeros((k, t, m.nv), dtype=float)
            self._sens_out = wp.zeros((k, t, m.nsensordata), dtype=float)
            self._peak = wp.zeros(6, dtype=int)
            # The fused RNE pass's buffer, allocated before the capture that will use it.
            self._cfrc_scratch = wp.empty_like(self._wdata.cfrc_int) if fused_tree else None
        # Host ends of the graph's copies: the start state in, the buffer peaks out. Pinned, so
        # the copies are nodes of the graph itself and a rollout makes one launch and one sync.
        self._peak_host = wp.zeros(6, dtype=int, device="cpu", pinned=self.device.is_cuda)
        self._state_host = wp.zeros(m.nq + m.nv, dtype=float, device="cpu",
                                    pinned=self.device.is_cuda)
        self._state_host_np = self._state_host.numpy()  # a view: writes reach the pinned buffer
        self._capture()

    # -- construction -----------------------------------------------------------------------------

    def _put_batched(self, hosts: Sequence[Any]) -> Any:
        """The device model, with fields that differ between variants stored as (V, ...)."""
        stacked = _batched_fields(hosts)
        top = {p: len(hosts) for p in stacked if "." not in p}
        model = mjw.put_model(self._host_variants[0], batch_sizes=top)
        for path, values in stacked.items():
            arr = _walk_get(model, path)
            if arr.shape[0] != values.shape[0]:  # an Option field: put_model gives it one row
                arr = wp.array(values, dtype=arr.dtype, device=self.device)
                arr._is_batched = True  # type: ignore[attr-defined]  # as put_model marks them
                _walk_set(model, path, arr)
            else:
                arr.assign(values)
        # The overflow bits are set whether or not MuJoCo Warp prints; printing from every
        # world's kernel would flood the console, and the engine raises an error instead.
        model.opt.warn_overflow = 0
        if self._graph_conditional is not None:
            model.opt.graph_conditional = self._graph_conditional
        if self.device.is_cuda and not wp.is_conditional_graph_supported():
            # Without conditional graph nodes (CUDA < 12.4) the solver's convergence loop cannot
            # be captured; it then runs opt.iterations iterations every step.
            model.opt.graph_conditional = False
        return model

    def _write_static_geom_poses(self) -> None:
        """Write each world's variant's poses of world-attached geoms into the device data.

        MuJoCo Warp computes the poses of geoms welded to the world only once, in make_data, from
        the model it is given, and its kinematics never updates them. Without this, every world
        would collide with variant 0's static obstacles, and set_fields could not move them.
        """
        k, v = self.num_samples, len(self._host_variants)
        pos, mat = [], []
        for m in self._host_variants:
            d = mujoco.MjData(m)
            mujoco.mj_kinematics(m, d)
            pos.append(d.geom_xpos.copy())
            mat.append(d.geom_xmat.reshape(m.ngeom, 3, 3).copy())
        index = np.arange(k) % v
        # Dynamic geoms are overwritten by the kinematics of every step, so all rows may go.
        self._wdata.geom_xpos.assign(np.stack(pos)[index].astype(np.float32))
        self._wdata.geom_xmat.assign(np.stack(mat)[index].astype(np.float32))

    def _run_horizon(self) -> None:
        """Launch one whole rollout: reset, start state, T x (controls, substeps, record)."""
        with self.tree_passes():
            self._launch_horizon()

    def tree_passes(self) -> contextlib.AbstractContextManager[None]:
        """The context the engine steps its model in: MuJoCo Warp's tree passes or fused ones."""
        if not self.fused_tree:
            return contextlib.nullcontext()
        return warp_tree.fused_tree_passes(self._cfrc_scratch)

    def _launch_horizon(self) -> None:
        m, d = self._wmodel, self._wdata
        k = self.num_samples
        wp.copy(self._state0, self._state_host)
        mjw.reset_data(m, d, reset=self._reset_mask)
        wp.launch(_set_state_kernel, dim=k, inputs=[self._state0, self._controls],
                  outputs=[d.qpos, d.qvel, d.ctrl])
        self._peak.zero_()
        for t in range(self.horizon):
            for sub in range(self.substeps):
                # Only the last substep's sensors are recorded: the others skip the sensor
                # stages (and the memset and rne_postconstraint that serve them).
                skip = self._skip_unrecorded_sensors and sub < self.substeps - 1
                flags = m.opt.disableflags
                if skip:
                    m.opt.disableflags = flags | int(mjw.DisableBit.SENSOR)
                try:
                    mjw.step(m, d)
                finally:
                    m.opt.disableflags = flags
            wp.launch(_record_kernel, dim=k,
                      inputs=[d.qpos, d.qvel, d.sensordata, t, self._controls, d.nacon,
                              d.ncollision, d.nefc, d.overflow, d.solver_niter],
                      outputs=[self._qpos_out, self._qvel_out, self._sens_out, d.ctrl,
                               self._peak])
        wp.copy(self._peak_host, self._peak)

    def _capture(self) -> None:
        """On CUDA, build every kernel with one eager rollout, then capture the horizon."""
        self._graph = None
        if not self.device.is_cuda:
            return
        with wp.ScopedDevice(self.device):
            # Kernels are compiled and loaded on first launch, which a capture cannot do.
            self._run_horizon()
            wp.synchronize_device(self.device)
            with wp.ScopedCapture(device=self.device) as capture:
                self._run_horizon()
        self._graph = capture.graph

    @property
    def uses_cuda_graph(self) -> bool:
        """True when rollouts replay one captured CUDA graph (CUDA devices)."""
        return self._graph is not None

    # -- the interface ----------------------------------------------------------------------------

    def rollout(self, state: State, controls: Any) -> Trajectory:
        """Roll ``controls`` (K, T, nu) out of ``state``; returns (K, T, ...) float32 JAX views.

        Raises:
            ValueError: wrong shapes, or a state that is not finite.
            WarpOverflowError: a world ran out of contact or constraint rows (see message).
        """
        if self._closed:
            raise RuntimeError("this WarpEngine was closed; build a new one")
        self.check_inputs(state, controls)
        qpos0 = np.asarray(state.qpos, dtype=np.float32)
        qvel0 = np.asarray(state.qvel, dtype=np.float32)
        if not (np.isfinite(qpos0).all() and np.isfinite(qvel0).all()):
            raise ValueError(f"state must be finite, got qpos {state.qpos} and qvel {state.qvel}")
        with wp.ScopedDevice(self.device):
            # The previous rollout has finished (it synchronized), so the pinned buffer is free.
            self._state_host_np[: self.model.nq] = qpos0
            self._state_host_np[self.model.nq:] = qvel0
            self._load_controls(controls)
            if self._graph is not None:
                wp.capture_launch(self._graph)
            else:
                self._run_horizon()
            # Only Warp's stream: work JAX has queued on its own streams need not finish here.
            wp.synchronize_stream(self.device)
        self._check_overflow()
        # New JAX arrays over the same buffers on every call, never kept ones: JAX takes an
        # array to be immutable and keeps the host copy np.asarray made of it, so a kept view
        # would read the first rollout's values on the host forever after (seen on a GPU).
        return self._import_outputs()

    def _import_outputs(self) -> Trajectory:
        """The output buffers as JAX arrays (DLPack)."""
        return Trajectory(qpos=self._to_jax(self._qpos_out), qvel=self._to_jax(self._qvel_out),
                          sensordata=self._to_jax(self._sens_out), layout=self.layout)

    def _load_controls(self, controls: Any) -> None:
        """Copy (K, T, nu) controls into the device buffer the graph reads."""
        if self.model.nu == 0:
            return
        if isinstance(controls, jax.Array) and self._same_device(controls):
            src = jnp.asarray(controls, dtype=jnp.float32)
            # Warp's stream must not read the array before JAX has finished writing it.
            src.block_until_ready()
            # A bare pointer view: no DLPack round trip on every call.
            view: Any = wp.array(ptr=src.unsafe_buffer_pointer(), shape=self._controls.shape,
                            dtype=float, device=self.device)
            wp.copy(self._controls, view)
        else:
            self._controls.assign(np.ascontiguousarray(np.asarray(controls), dtype=np.float32))

    def _same_device(self, x: jax.Array) -> bool:
        devices = x.devices()
        if len(devices) != 1:
            return False
        (dev,) = devices
        if self.device.is_cuda:
            return dev.platform == "gpu" and dev.id == self.device.ordinal
        return dev.platform == "cpu"

    @staticmethod
    def _to_jax(arr: Any) -> jax.Array:
        if arr.size == 0:  # DLPack of an empty buffer is not portable; nothing to share anyway
            return jnp.zeros(arr.shape, dtype=jnp.float32)
        return wp.to_jax(arr)

    def _check_overflow(self) -> None:
        contacts, collisions, rows, bits, niter_max, niter_sum = (
            int(x) for x in self._peak_host.numpy())
        steps = self.num_samples * self.horizon  # sampled once per control step
        self.usage = BufferUsage(contacts, collisions, rows, self.naconmax, self.njmax, bits,
                                 niter_max, niter_sum / steps)
        fatal = bits & _FATAL_OVERFLOW
        if not fatal:
            return
        k = self.num_samples
        names = [f.name for f in mjw_types.OverflowType
                 if f.value and f.value & (f.value - 1) == 0 and fatal & f.value]
        head = (f"MuJoCo Warp overflowed its buffers in this rollout ({', '.join(names)}), so "
                "contacts or constraints were dropped and the physics is wrong. ")
        flags = mjw_types.OverflowType
        if fatal & (flags.BROADPHASE | flags.NARROWPHASE | flags.CCD):
            need = max(contacts, collisions)
            suggest = max(self.nconmax + 1, math.ceil(1.5 * need / k))
            raise WarpOverflowError(
                head + f"Up to {contacts} contacts ({collisions} candidate pairs) at one step in "
                f"all {k} worlds, but the pool holds naconmax = nconmax x K = {self.nconmax} x "
                f"{k} = {self.naconmax}. Build the engine with a larger nconmax, e.g. "
                f"WarpEngine(..., nconmax={suggest}) or make_engine('warp', ..., "
                f"nconmax={suggest})."
            )
        if fatal & flags.NEFC:
            suggest = max(self.njmax + 1, math.ceil(1.5 * rows))
            raise WarpOverflowError(
                head + f"A world needed {rows} constraint rows but njmax = {self.njmax} per "
                f"world. Build the engine with a larger njmax, e.g. WarpEngine(..., "
                f"njmax={suggest}) or make_engine('warp', ..., njmax={suggest})."
            )
        raise WarpOverflowError(
            head + f"(nconmax = {self.nconmax}, njmax = {self.njmax} per world.) See "
            "mujoco_warp.OverflowType for the buffer each flag names; a larger nconmax also "
            "raises the CCD buffers (naccdmax)."
        )

    def set_fields(self, edits: FieldEdits) -> None:
        """Apply ``edits`` to every variant and upload the result (see :data:`FieldEdits`).

        Each variant is put again with ``mujoco_warp.put_model`` (so fields MuJoCo Warp derives
        stay consistent) and the fields that changed are copied into the device arrays the
        captured graph reads. Only when the edit changes what the kernels bake in (e.g. contact
        filtering) or a field's shape is the model rebuilt and the horizon captured again.
        """
        if self._closed:
            raise RuntimeError("this WarpEngine was closed; build a new one")
        for m in self._host_variants:
            apply_edits(m, edits)
        hosts = _host_models(self._host_variants)
        statics = _statics(hosts[0])
        same_statics = len(statics) == len(self._statics) and all(
            p == q and _same(a, b) for (p, a), (q, b) in zip(statics, self._statics, strict=True)
        )
        with wp.ScopedDevice(self.device):
            self._write_static_geom_poses()
            if same_statics and self._upload_in_place(hosts):
                self._hosts = hosts
                return
            self._statics = statics
            self._hosts = hosts
            self._wmodel = self._put_batched(hosts)
        self._capture()

    def _upload_in_place(self, hosts: Sequence[Any]) -> bool:
        """Copy changed field values into the live device arrays; False if a shape would change."""
        old = [list(_walk(h)) for h in self._hosts]
        new = [list(_walk(h)) for h in hosts]
        updates = []
        for i, (path, _, _, value, spec) in enumerate(new[0]):
            if not isinstance(value, wp.array):
                continue
            if all(_same(n[i][3], o[i][3]) for n, o in zip(new, old, strict=True)):
                continue
            live = _walk_get(self._wmodel, path)
            if not _is_world_batchable(spec):
                if not all(_same(value, n[i][3]) for n in new[1:]):
                    return False  # a shared field now differs: the rebuild says so clearly
                rows = value.numpy()
            else:
                rows = np.stack([n[i][3].numpy()[0] for n in new])  # (V, ...) a row per variant
            if _is_world_batchable(spec) and live.shape[0] == 1:
                if not all(np.array_equal(r, rows[0]) for r in rows[1:]):
                    return False  # the field now differs between variants: needs (V, ...)
                rows = rows[:1]
            if rows.shape[: live.ndim] != live.shape:
                return False
            updates.append((live, rows))
        for live, rows in updates:
            live.assign(np.ascontiguousarray(rows))
        return True

    def close(self) -> None:
        """Drop the graph and device buffers; the engine cannot roll out afterwards."""
        self._graph = None
        self._wmodel = None
        self._wdata = None
        self._controls = self._qpos_out = self._qvel_out = self._sens_out = None
        self._closed = True
