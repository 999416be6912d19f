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
from collections.abc import Mapping, Sequence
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
            diverged (:func:`mppi_gym.planners.formulas.rollout_diverged`).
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
        num_samples: K >= 1 rollouts per call (all groups together).
        horizon: T >= 1 control steps per rollout.
        substeps: physics steps per control step (the control is held for all of them).
        settings: the engine's own settings (:attr:`Settings`, from :mod:`mppi_gym.settings`);
            None: their defaults.
        groups: G >= 1 row groups (independent episodes planned in one call): rows
            g Kg .. (g + 1) Kg - 1 (Kg = K / G, K a multiple of G) form group g, which rolls
            out of its own start state (``rollout`` takes states (G, nq) and (G, nv)) on its own
            copies of the V variants (:meth:`set_group_fields`); row g Kg + k uses group g's
            variant k mod V. Only engines with :attr:`supports_groups` take G > 1.
    """

    name: ClassVar[str]
    # The engine's settings class (mppi_gym.settings); ``settings=None`` means its defaults.
    Settings: ClassVar[type]
    # Whether variants may differ in mesh geometry (MuJoCo Warp shares meshes between worlds).
    varies_meshes: ClassVar[bool] = True
    # Whether the engine rolls out several row groups (episodes) of their own states and model
    # copies in one call (``groups`` > 1).
    supports_groups: ClassVar[bool] = False
    # Whether the same state, controls and model give the same trajectory bit for bit, run
    # after run (MuJoCo C does; MuJoCo Warp's contact pool fills in atomic order).
    deterministic: ClassVar[bool] = True

    def __init__(
        self,
        variants: Sequence[mujoco.MjModel],
        num_samples: int,
        horizon: int,
        substeps: int = 1,
        settings: Any = None,
        *,
        groups: int = 1,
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
        if isinstance(groups, bool) or not isinstance(groups, int | np.integer) or groups < 1:
            raise ValueError(f"groups must be an int >= 1, got {groups!r}")
        if groups > 1 and not self.supports_groups:
            raise ValueError(f"the {self.name!r} engine rolls out one group (one episode) per "
                             f"call, got groups={groups}; use the 'mujoco' or 'warp' engine to "
                             "plan several episodes in one call")
        if num_samples % groups:
            raise ValueError(f"num_samples={num_samples} is not a multiple of groups={groups}: "
                             "every group has the same number of rows")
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
        self.groups = int(groups)
        self.group_size = self.num_samples // self.groups  # Kg, the rows of one group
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
        """Refuse a state that is neither one (qpos (nq,), qvel (nv,)) nor one per group
        ((G, nq), (G, nv)), or controls that are not (K, T, nu)."""
        self.check_state(state)
        expected = (self.num_samples, self.horizon, self.model.nu)
        if tuple(np.shape(controls)) != expected:
            raise ValueError(f"controls must have shape (K, T, nu) = {expected}, "
                             f"got {tuple(np.shape(controls))}")

    def check_state(self, state: State) -> None:
        """Refuse a state that is neither one (qpos (nq,), qvel (nv,)) nor one per group
        ((G, nq), (G, nv))."""
        m = self.model
        shapes = (np.shape(state.qpos), np.shape(state.qvel))
        if shapes != ((m.nq,), (m.nv,)) and shapes != ((self.groups, m.nq),
                                                         (self.groups, m.nv)):
            per_group = (f" or, one per group, ({self.groups}, {m.nq}) and ({self.groups}, "
                         f"{m.nv})" if self.groups > 1 else "")
            raise ValueError(
                f"state must have qpos ({m.nq},) and qvel ({m.nv},){per_group}, got "
                f"{shapes[0]} and {shapes[1]}"
            )

    @abc.abstractmethod
    def rollout(self, state: State, controls: Array) -> Trajectory:
        """Roll ``controls`` (K, T, nu) out of ``state``; see :class:`Trajectory`.

        The arrays are valid until the next call: engines reuse their output buffers, so copy
        them to keep them.
        """

    @abc.abstractmethod
    def set_fields(self, edits: FieldEdits) -> None:
        """Apply the same model-field edits to every variant (see :data:`FieldEdits`), in
        every group."""

    def set_group_fields(self, group: int, edits: FieldEdits) -> None:
        """Apply model-field edits to group ``group``'s copies of the variants only (a scene
        that differs between the episodes planned together). With one group: :meth:`set_fields`.
        """
        self.check_group(group)
        if self.groups > 1:  # an engine with supports_groups overrides this method
            raise NotImplementedError(f"the {self.name!r} engine cannot edit one group")
        self.set_fields(edits)

    def check_group(self, group: Any) -> None:
        """Refuse ``group`` unless it is an int in 0..G-1."""
        if isinstance(group, bool) or not isinstance(group, int | np.integer) or not (
                0 <= group < self.groups):
            raise ValueError(f"group must be an int in 0..{self.groups - 1}, got {group!r}")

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
