"""The engine interface: roll K control sequences out of one state through a MuJoCo model.

An engine owns V model variants (domain randomization, see :mod:`mppi_gym.randomization`);
rollout ``k`` uses variant ``k mod V``. Everything a cost reads comes back in a
:class:`Trajectory`: joint positions, joint velocities and the model's sensors, one entry per
control step. ``qpos[:, t]`` and ``qvel[:, t]`` are the state x_{t+1} reached after control v_t, and
``sensordata[:, t]`` is what the sensors read at that same state, so the cost of step t is
C(x_{t+1}, v_t) and sees what v_t does. MuJoCo computes a step's sensors before it integrates,
so an engine takes them from the next physics step (the next control applied, which only the
acceleration-stage sensors such as contact forces depend on) and, after the last control step,
from one more forward pass with the last control held. The world's ``env.step`` reads its cost
and metrics at the state it reached, with the action held.
"""

from __future__ import annotations

import abc
import dataclasses
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import jax
import mujoco
import numpy as np

Array = Any  # np.ndarray or jax.Array: engines return whichever their cost pipeline wants.


@dataclasses.dataclass(frozen=True)
class SensorLayout:
    """Where each named sensor lives in ``sensordata``: ``name -> (address, dimension)``."""

    entries: tuple[tuple[str, int, int], ...]

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> SensorLayout:
        entries = []
        for i in range(model.nsensor):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i) or f"sensor{i}"
            entries.append((name, int(model.sensor_adr[i]), int(model.sensor_dim[i])))
        return cls(tuple(entries))

    def slice(self, name: str) -> slice:
        for entry, adr, dim in self.entries:
            if entry == name:
                return slice(adr, adr + dim)
        known = ", ".join(e[0] for e in self.entries) or "none"
        raise KeyError(f"no sensor named {name!r} in the model; its sensors are: {known}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trajectory:
    """K rolled-out trajectories of T control steps.

    Attributes:
        qpos: (K, T, nq) joint positions after each control step.
        qvel: (K, T, nv) joint velocities after each control step.
        sensordata: (K, T, nsensordata) sensor readings at the state after each control
            step (see the module docstring).
        layout: static map from sensor names to columns of ``sensordata``.
        diverged: (K,) bool, rollouts the engine saw go unstable (MuJoCo C resets a simulation
            whose state or acceleration blows up, after which its state looks calm); None where
            the engine does not flag them. The agent also treats a non-finite or huge state as
            diverged (:func:`mppi_gym.agents.formulas.rollout_diverged`).
        rolled: (K,) bool, False for samples a time budget left out (their rows hold stale
            states: the agent gives them weight zero); None: all K were rolled out.
    """

    qpos: Array
    qvel: Array
    sensordata: Array
    layout: SensorLayout = dataclasses.field(metadata={"static": True})
    diverged: Array | None = None
    rolled: Array | None = None

    def sensor(self, name: str) -> Array:
        """(K, T, dim) readings of the sensor called ``name``."""
        return self.sensordata[..., self.layout.slice(name)]


@dataclasses.dataclass(frozen=True)
class State:
    """What a real robot measures: joint positions (nq,) and velocities (nv,)."""

    qpos: np.ndarray
    qvel: np.ndarray


FieldEdits = Mapping[str, tuple[np.ndarray, np.ndarray]]
"""Model-field edits applied to every variant: ``field -> (indices, values)``, e.g.
``{"geom_size": (ids (n,), sizes (n, 3))}``. Used for scene parameters a task reads from the
observation (obstacle layout) and that are not part of the MuJoCo state."""


class Engine(abc.ABC):
    """Rolls out ``num_samples`` control sequences of ``horizon`` steps in parallel.

    Args:
        variants: V >= 1 compiled models with the same size signature; rollout k uses k mod V.
        num_samples: K >= 1 rollouts per call.
        horizon: T >= 1 control steps per rollout.
        substeps: physics steps per control step (the control is held for all of them).
        settings: the engine's own settings (:attr:`Settings`, from :mod:`mppi_gym.settings`);
            None: their defaults.
    """

    name: ClassVar[str]
    # The engine's settings class (mppi_gym.settings); ``settings=None`` means its defaults.
    Settings: ClassVar[type]
    # Whether variants may differ in mesh geometry (MuJoCo Warp shares meshes between worlds).
    varies_meshes: ClassVar[bool] = True

    def __init__(
        self,
        variants: Sequence[mujoco.MjModel],
        num_samples: int,
        horizon: int,
        substeps: int = 1,
        settings: Any = None,
    ) -> None:
        if settings is None:
            settings = self.Settings()
        if not isinstance(settings, self.Settings):
            raise TypeError(f"the {self.name!r} engine takes {self.Settings.__name__}, got "
                            f"{type(settings).__name__}: {settings!r}")
        self.settings = settings
        if len(variants) < 1:
            raise ValueError("an engine needs at least one model variant, got an empty list")
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        first = variants[0]
        for i, m in enumerate(variants):
            sig = (m.nq, m.nv, m.nu, m.na, m.nsensordata, m.ngeom, m.nbody)
            if sig != (first.nq, first.nv, first.nu, first.na, first.nsensordata, first.ngeom,
                       first.nbody):
                raise ValueError(f"variant {i} has another size signature than variant 0: {sig}")
        self.variants = list(variants)
        self.model = first
        self.num_samples = int(num_samples)
        self.horizon = int(horizon)
        self.substeps = int(substeps)
        self.layout = SensorLayout.from_model(first)

    def memory_estimate(self) -> int:
        """Bytes the engine's K-sized buffers take (the recorded trajectories by default;
        engines add their simulation state), known before anything large is allocated.

        A lower bound: one-time allocations (compiled modules, a captured CUDA graph, memory
        pools) come on top, a few hundred MiB for MuJoCo Warp on a GPU (benchmarks/NOTES.md)."""
        m = self.model
        return 8 * self.num_samples * self.horizon * (m.nq + m.nv + m.nsensordata)

    def available_memory(self) -> int | None:
        """Bytes free where the buffers go (host memory by default); None if unknown."""
        return available_host_memory()

    def check_memory(self) -> None:
        """Refuse sizes whose buffers cannot fit, before allocating them.

        Raises:
            ValueError: the estimate exceeds the available memory; names both and the sizes.
        """
        needed, available = self.memory_estimate(), self.available_memory()
        if available is not None and needed > available:
            raise ValueError(
                f"the {self.name!r} engine needs at least {needed / 2**30:.2f} GiB for "
                f"num_samples={self.num_samples} rollouts of horizon={self.horizon} steps "
                f"(x {self.substeps} substeps), but only {available / 2**30:.2f} GiB is free "
                "where they go; lower num_samples or horizon")

    @property
    def control_dt(self) -> float:
        """Seconds of simulated time per control step."""
        return float(self.model.opt.timestep) * self.substeps

    def check_inputs(self, state: State, controls: Array) -> None:
        m = self.model
        if np.shape(state.qpos) != (m.nq,) or np.shape(state.qvel) != (m.nv,):
            raise ValueError(
                f"state must have qpos ({m.nq},) and qvel ({m.nv},), got "
                f"{np.shape(state.qpos)} and {np.shape(state.qvel)}"
            )
        expected = (self.num_samples, self.horizon, m.nu)
        if tuple(np.shape(controls)) != expected:
            raise ValueError(f"controls must have shape (K, T, nu) = {expected}, "
                             f"got {tuple(np.shape(controls))}")

    @abc.abstractmethod
    def rollout(self, state: State, controls: Array) -> Trajectory:
        """Roll ``controls`` (K, T, nu) out of ``state``; see :class:`Trajectory`.

        The arrays are valid until the next call: engines reuse their output buffers, so copy
        them to keep them.
        """

    @abc.abstractmethod
    def set_fields(self, edits: FieldEdits) -> None:
        """Apply the same model-field edits to every variant (see :data:`FieldEdits`)."""

    def close(self) -> None:  # noqa: B027 - optional hook, most engines hold nothing to free
        """Release threads or device memory; the engine is unusable afterwards."""


def available_host_memory() -> int | None:
    """Bytes of host memory new allocations can get: the smaller of what the machine has free
    (Linux: MemAvailable) and what the process's address-space limit (``ulimit -v``,
    RLIMIT_AS) leaves above its current virtual size; None if the platform says neither.

    Under an address-space limit the machine's free memory is not the bound: an allocation
    past the limit fails inside XLA or MuJoCo and aborts the process, so the check must see
    the limit to refuse such a K with an error instead.
    """
    bounds = [b for b in (_free_memory(), _address_space_left()) if b is not None]
    return min(bounds) if bounds else None


def _free_memory() -> int | None:
    """The machine's free memory in bytes (Linux: MemAvailable), None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _address_space_left() -> int | None:
    """Bytes the soft RLIMIT_AS leaves above the process's virtual size (VmSize), 0 at worst;
    the limit itself where the size is unknown; None without a limit."""
    try:
        import resource  # POSIX only
    except ImportError:
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return max(0, soft - int(line.split()[1]) * 1024)
    except OSError:
        pass
    return int(soft)  # no way to know how much of it is used: at most all of it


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
