"""The ``warp`` engine: K rollouts as K worlds of one MuJoCo Warp Data, the horizon as one graph.

:class:`WarpEngine` puts its model variants on the device as one batched model
(:mod:`.batching`), sizes MuJoCo Warp's buffers (:mod:`.sizing`), steps with MuJoCo Warp's own step
and runs the rollout's device work through a
:class:`~.horizon.Horizon` (on CUDA: one captured graph per rollout).

The recorded buffers reach JAX through DLPack without a copy, so the cost runs on the same device.
They are the engine's own buffers: a :class:`~mppi_gym.engines.base.Trajectory` stays valid until
the next rollout, which overwrites it (copy it to keep it). After every rollout the overflow flags
of all worlds are read back and an overflow raises
:class:`~mppi_gym.engines.warp.diagnostics.WarpOverflowError`, never wrong physics.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import mujoco_warp as mjw
import numpy as np
import warp as wp

from mppi_gym.engines.base import Engine, FieldEdits, State, Trajectory
from mppi_gym.engines.model_edits import apply_edits
from mppi_gym.engines.warp import batching
from mppi_gym.engines.warp.diagnostics import (
    BufferUsage,
    WarpOverflowError,
    overflow_message,
    read_usage,
)
from mppi_gym.engines.warp.horizon import Horizon
from mppi_gym.engines.warp.sizing import contact_buffer_sizes, data_bytes_per_world
from mppi_gym.settings import WarpSettings

__all__ = ["StageTimer", "WarpEngine"]

StageTimer = Callable[[str, float], None]
"""Called by :meth:`WarpEngine.rollout` after each stage with (stage name, seconds it took)."""

def _resolve_device(device: str | None) -> Any:
    wp.init()
    if device is None:
        return wp.get_device("cuda:0" if wp.get_cuda_device_count() > 0 else "cpu")
    try:
        return wp.get_device(device)
    except (RuntimeError, ValueError) as err:
        raise ValueError(
            f"Warp has no device {device!r} (it sees {[str(d) for d in wp.get_devices()]}); "
            "pass WarpSettings(device='cpu') or device=None to pick CUDA when present"
        ) from err


class WarpEngine(Engine):
    """Rolls out K samples as K MuJoCo Warp worlds; on CUDA the horizon is one captured graph.

    Args:
        variants: V compiled models of one size signature; world k uses variant k mod V. They
            are copied: :meth:`set_fields` edits the engine's copies, never the caller's models.
        num_samples: K, the number of worlds.
        horizon: T control steps per rollout.
        substeps: physics steps per control step, the control held for all of them.
        settings: :class:`~mppi_gym.settings.WarpSettings`; None: its defaults. Frozen: to
            change one, build a new engine.
        groups: G row groups (episodes planned together, see :class:`~.base.Engine`): rows
            g Kg .. (g + 1) Kg - 1 roll out of group g's state on group g's own copies of the V
            variants (:meth:`set_group_fields`). The batched model holds G x V copies, in the
            order v G + g, and world w is row (w mod G) Kg + w div G (:mod:`.kernels`): world
            w reads copy w mod (G V), which is variant k mod V of its group g for its row
            g Kg + k, so one graph of K worlds plans all G episodes.

    Raises:
        ValueError: Warp has no such device; variants differ in a field MuJoCo Warp shares
            between worlds (meshes, the tree).

    :meth:`rollout` is the public stages in this order, each of which may also be called on
    its own (profiling): :meth:`write_state`, :meth:`load_controls`, :meth:`launch`,
    :meth:`synchronize`, :meth:`check_overflow`, :meth:`outputs`. With :attr:`stage_timer` set,
    rollout calls it after each stage with the stage's name and seconds.

    Outputs are float32 JAX arrays on the engine's device, views of the engine's buffers (no
    copy) that the next rollout overwrites. :attr:`usage` tells how full the contact and
    constraint buffers got in the last rollout.
    """

    name = "warp"
    Settings = WarpSettings
    settings: WarpSettings
    varies_meshes = False
    supports_groups = True
    deterministic = False
    # rollout's stages, in order: the names stage_timer receives.
    STAGES = ("write_state", "load_controls", "launch", "synchronize", "check_overflow",
              "outputs")

    def __init__(
        self,
        variants: Sequence[mujoco.MjModel],
        num_samples: int,
        horizon: int,
        substeps: int = 1,
        settings: WarpSettings | None = None,
        *,
        groups: int = 1,
    ) -> None:
        super().__init__(variants, num_samples, horizon, substeps, settings, groups=groups)
        s = self.settings
        self._device = _resolve_device(s.device)
        self.stage_timer: StageTimer | None = None
        self._closed = False
        self._launched = False  # launch() queued work that synchronize() has not waited for
        self._usage: BufferUsage | None = None
        # The engine's own MjModels (set_fields edits them), with its solver iterations: group
        # g's copies of the V variants, and all G x V in the batched model's order v G + g.
        copies = batching.engine_copies(self.variants, s.iterations, s.ls_iterations)
        self._group_copies = [copies] + [[m.__copy__() for m in copies]
                                         for _ in range(1, self.groups)]
        self._mj_copies = [group[v] for v in range(len(copies)) for group in self._group_copies]
        m0 = self._mj_copies[0]
        # Sensors do not feed back into the dynamics, so the substeps that are not recorded may
        # skip them, unless sensor or actuator histories (delays) or plugins read every step.
        skip_sensors = s.skip_unrecorded_sensors and m0.nhistory == 0 and m0.nplugin == 0
        # Each copy put on Warp's CPU device: what the device model is compared and built from.
        self._cpu_models = batching.put_on_cpu(self._mj_copies)
        self._baked = batching.baked_fields(self._cpu_models[0])
        default_ncon, default_nj = contact_buffer_sizes(m0, self._cpu_models[0])
        self._nconmax = s.nconmax if s.nconmax is not None else default_ncon
        self._njmax = s.njmax if s.njmax is not None else default_nj
        self._world_bytes = data_bytes_per_world(m0, self._nconmax, self._njmax)
        self.check_memory()

        model = self._device_model(self._cpu_models)
        with wp.ScopedDevice(self._device):
            data = mjw.make_data(m0, nworld=self.num_samples, nconmax=self._nconmax,
                                 njmax=self._njmax)
            step: Callable[[Any, Any], None] = mjw.step
        self._naconmax = int(data.naconmax)
        self._horizon = Horizon(model, data, step, self.horizon, self.substeps, skip_sensors,
                                self._device, self.groups)
        batching.write_static_geom_poses(data, self._mj_copies)
        self._horizon.capture()

    def memory_estimate(self) -> int:
        # The K worlds of MuJoCo Warp's Data and the horizon's recorded float32 buffers.
        m = self.model
        recorded = 4 * self.num_samples * self.horizon * (m.nq + m.nv + m.nsensordata + m.nu)
        return self.num_samples * self._world_bytes + recorded

    def available_memory(self) -> int | None:
        if self._device.is_cuda:
            return int(self._device.free_memory)
        return super().available_memory()

    # -- read-only state, for profiling ------------------------------------------------------------

    @property
    def device(self) -> Any:
        """The Warp device the worlds live on."""
        return self._device

    @property
    def warp_model(self) -> Any:
        """The device ``mujoco_warp.Model`` of all variants (varying fields as (V, ...))."""
        return self._horizon.model

    @property
    def warp_data(self) -> Any:
        """The device ``mujoco_warp.Data`` of the K worlds."""
        return self._horizon.data

    @property
    def step_function(self) -> Callable[[Any, Any], None]:
        """What steps the worlds: ``mujoco_warp.step``."""
        return self._horizon.step_function

    @property
    def uses_cuda_graph(self) -> bool:
        """True when rollouts replay one captured CUDA graph (CUDA devices)."""
        return self._horizon.graph is not None

    @property
    def skips_unrecorded_sensors(self) -> bool:
        """Whether substeps that are not recorded skip the sensor stages (see WarpSettings)."""
        return self._horizon.skip_sensors

    @property
    def nconmax(self) -> int:
        """Contacts allocated per world."""
        return self._nconmax

    @property
    def njmax(self) -> int:
        """Constraint rows allocated per world."""
        return self._njmax

    @property
    def naconmax(self) -> int:
        """Contacts allocated for all worlds together (MuJoCo Warp's pool, nconmax x K)."""
        return self._naconmax

    @property
    def usage(self) -> BufferUsage | None:
        """Buffer use of the last :meth:`check_overflow` (None before the first)."""
        return self._usage

    # -- the rollout, stage by stage -------------------------------------------------------------

    def rollout(self, state: State, controls: Any) -> Trajectory:
        """Roll ``controls`` (K, T, nu) out of ``state`` (one, or one per group: qpos (G, nq),
        qvel (G, nv)); returns (K, T, ...) float32 JAX views.

        Raises:
            ValueError: wrong shapes, or a state that is not finite.
            WarpOverflowError: a world ran out of contact or constraint rows (see message).
        """
        timer = self.stage_timer
        if timer is not None:
            return self._timed_rollout(state, controls, timer)
        self.write_state(state)
        self.load_controls(controls)
        self.launch()
        self.synchronize()
        self.check_overflow()
        return self.outputs()

    def _timed_rollout(self, state: State, controls: Any, timer: StageTimer) -> Trajectory:
        stages: tuple[Callable[[], Any], ...] = (
            lambda: self.write_state(state), lambda: self.load_controls(controls), self.launch,
            self.synchronize, self.check_overflow, self.outputs)
        result: Any = None
        for name, stage in zip(self.STAGES, stages, strict=True):
            start = time.perf_counter()
            result = stage()
            timer(name, time.perf_counter() - start)
        return result

    def write_state(self, state: State) -> None:
        """Check ``state`` (qpos (nq,) and qvel (nv,), or one per group: (G, nq) and (G, nv);
        finite) and put it into the pinned host buffer that :meth:`launch` copies every
        world's start state from."""
        self._check_open()
        self._check_synchronized("write_state")  # the running launch may still read the buffer
        self.check_state(state)
        m = self.model
        qpos0 = np.asarray(state.qpos, dtype=np.float32)
        qvel0 = np.asarray(state.qvel, dtype=np.float32)
        if not (np.isfinite(qpos0).all() and np.isfinite(qvel0).all()):
            raise ValueError(f"state must be finite, got qpos {state.qpos} and qvel {state.qvel}")
        self._horizon.state_host_np[:, :m.nq] = qpos0  # one row broadcasts to every group
        self._horizon.state_host_np[:, m.nq:] = qvel0

    def load_controls(self, controls: Any) -> None:
        """Copy (K, T, nu) controls into the device buffer the rollout reads.

        ``controls``: a numpy array, or a JAX array (copied device to device when it lives on
        the engine's device).
        """
        self._check_open()
        expected = (self.num_samples, self.horizon, self.model.nu)
        if tuple(np.shape(controls)) != expected:
            raise ValueError(f"controls must have shape (K, T, nu) = {expected}, "
                             f"got {tuple(np.shape(controls))}")
        self._horizon.load_controls(controls)

    def launch(self) -> None:
        """Queue the whole rollout on Warp's stream: replay the captured graph on CUDA, or run
        its kernels one by one on Warp's CPU device. :meth:`synchronize` waits for it."""
        self._check_open()
        self._horizon.launch()
        self._launched = True

    def synchronize(self) -> None:
        """Wait for the work queued on Warp's stream (:meth:`launch`, :meth:`step`)."""
        self._check_open()
        self._horizon.synchronize()
        self._launched = False

    def check_overflow(self) -> BufferUsage:
        """The buffer use of the last rollout (also kept as :attr:`usage`).

        Raises:
            WarpOverflowError: contacts or constraint rows were dropped; the message names the
                setting to raise (``nconmax`` or ``njmax``) and a value.
        """
        self._check_open()
        self._check_synchronized("check_overflow")
        usage = read_usage(self._horizon.peak_host.numpy(), self._naconmax, self._njmax,
                           self.num_samples * self.horizon)  # sampled once per control step
        self._usage = usage
        message = overflow_message(usage, self._nconmax, self.num_samples)
        if message is not None:
            raise WarpOverflowError(message)
        return usage

    def outputs(self) -> Trajectory:
        """The output buffers as a Trajectory of new (K, T, ...) float32 JAX arrays (DLPack).

        New JAX arrays over the same buffers on every call, never kept ones: JAX takes an
        array to be immutable and keeps the host copy np.asarray made of it, so a kept view
        would read the first rollout's values on the host forever after (seen on a GPU).
        """
        self._check_open()
        self._check_synchronized("outputs")
        qpos, qvel, sensordata = self._horizon.jax_outputs()
        return Trajectory(qpos=qpos, qvel=qvel, sensordata=sensordata, layout=self.layout)

    def shares_output_buffers(self, traj: Trajectory) -> bool:
        """Whether ``traj``'s arrays are views of this engine's output buffers (no copy)."""
        return self._horizon.shares_outputs((traj.qpos, traj.qvel, traj.sensordata))

    def step(self) -> None:
        """Queue one physics step of all K worlds from their current state, with the engine's
        step function and the sensors on (the recorded substep's step); for profiling.
        :meth:`synchronize` waits for it; the next rollout starts from its own state anyway."""
        self._check_open()
        with wp.ScopedDevice(self._device):
            self._horizon.physics_step(sensors=True)

    # -- construction and edits --------------------------------------------------------------------

    def _device_model(self, cpu_models: Sequence[Any]) -> Any:
        return batching.put_batched(self._mj_copies[0], cpu_models, self._device,
                                    self.settings.graph_conditional)

    def set_fields(self, edits: FieldEdits) -> None:
        """Apply ``edits`` to every variant and upload the result (see :data:`FieldEdits`).

        Each variant is put again with ``mujoco_warp.put_model`` (so fields MuJoCo Warp derives
        stay consistent) and the fields that changed are copied into the device arrays the
        captured graph reads. Only when the edit changes what the kernels bake in (e.g. contact
        filtering) or a field's shape is the model rebuilt and the horizon captured again.
        """
        self._check_open()
        for m in self._mj_copies:
            apply_edits(m, edits)
        self._upload(range(len(self._mj_copies)))

    def set_group_fields(self, group: int, edits: FieldEdits) -> None:
        """Apply ``edits`` to group ``group``'s copies of the variants only, and upload them as
        :meth:`set_fields` does."""
        self._check_open()
        self.check_group(group)
        for m in self._group_copies[group]:
            apply_edits(m, edits)
        # The copies of group g sit at v G + g of the batched model.
        self._upload(range(group, len(self._mj_copies), self.groups))

    def _upload(self, edited: range) -> None:
        """Put the edited copies (indices into the batched model's order) on Warp's CPU device
        again and copy what changed into the device model (or rebuild it)."""
        batching.clear_neutral_flags([self._mj_copies[i] for i in edited])
        cpu_models = list(self._cpu_models)
        for i, put in zip(edited, batching.put_on_cpu([self._mj_copies[i] for i in edited]),
                          strict=True):
            cpu_models[i] = put
        baked = batching.baked_fields(cpu_models[0])
        if self.groups > 1:
            for i in edited:  # what the kernels bake in is one for all worlds, every group's
                if not batching.same_baked_fields(batching.baked_fields(cpu_models[i]), baked):
                    raise ValueError(
                        f"the edit of group {i % self.groups} changes a setting MuJoCo Warp "
                        "shares between all worlds (an option, a size or a flag its kernels "
                        "bake in), which group 0 does not have; edit that for every group "
                        "with set_fields, or plan those episodes with separate engines")
        with wp.ScopedDevice(self._device):
            batching.write_static_geom_poses(self._horizon.data, self._mj_copies)
            if (batching.same_baked_fields(baked, self._baked) and batching.upload_in_place(
                    self._horizon.model, self._cpu_models, cpu_models)):
                self._cpu_models = cpu_models
                return
        self._baked, self._cpu_models = baked, cpu_models
        self._horizon.model = self._device_model(cpu_models)
        self._horizon.capture()

    def close(self) -> None:
        """Drop the graph and device buffers; the engine cannot roll out afterwards."""
        self._horizon.close()
        self._closed = True

    # -- helpers -------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this WarpEngine was closed; build a new one")

    def _check_synchronized(self, stage: str) -> None:
        if self._launched:
            raise RuntimeError(f"{stage}() after launch() needs synchronize() first: the "
                               "launched rollout may still be reading or writing its buffers")
