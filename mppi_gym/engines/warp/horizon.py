"""One rollout's device work: its buffers, its launch sequence, and that sequence as a CUDA graph.

A rollout is: copy the start state from a host buffer, reset every world, write the start state
and the first controls into every world, then for each of the T control steps take ``substeps``
physics steps and launch the record kernel (which also loads the next step's controls), then one
forward pass at the last state, and last copy the buffer peaks back to a host buffer. A physics
step computes its sensors before it integrates, so the sensors of control step t (at the state
x_{t+1} that control t produced) are those of control step t + 1's first physics step, and the
last control step's come from the final forward pass (the last control held). On a CUDA device
the whole sequence is captured once as a CUDA graph and each rollout replays it (one launch);
the two host buffers are pinned, so their copies are nodes of the graph itself. On Warp's CPU
device the same kernels are launched one by one.
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import mujoco_warp as mjw
import numpy as np
import warp as wp

from mppi_gym.engines.warp.diagnostics import PEAK_SLOTS
from mppi_gym.engines.warp.kernels import (
    record_kernel,
    record_sensors_kernel,
    start_state_kernel,
)

__all__ = ["Horizon"]


class Horizon:
    """The device side of rollouts of K worlds over T control steps.

    Args:
        model: the device ``mujoco_warp.Model``; :attr:`model` may be replaced (then
            :meth:`capture` again).
        data: the device ``mujoco_warp.Data`` of the K worlds.
        step_function: ``f(model, data)``, one physics step of all worlds; its ``forward``
            attribute, where it has one, is the forward pass (else ``mujoco_warp.forward``).
        horizon: T; substeps: physics steps per control step.
        skip_sensors: whether physics steps whose sensors are not recorded skip the sensor
            stages.
        device: the Warp device of ``model`` and ``data``.
        groups: G row groups, each rolling out of its own start state (world w is row
            (w mod G) K/G + w div G of the buffers below: :func:`.kernels.world_row`).

    Attributes (float32 unless noted; nq, nv, nu, nsensordata of the model):
        state_host: (G, nq + nv) host buffer, pinned on CUDA, the groups' start states are
            copied from; ``state_host_np`` is a numpy view of it.
        controls: (K, T, nu) device buffer the rollout reads its controls from.
        qpos, qvel, sensordata: (K, T, nq), (K, T, nv), (K, T, nsensordata) device outputs.
        peak_host: (6,) int host buffer, pinned on CUDA: the rollout's buffer peaks
            (diagnostics.PEAK_SLOTS), valid once the rollout has finished.
        graph: the captured CUDA graph, or None (Warp's CPU device).
    """

    def __init__(self, model: Any, data: Any, step_function: Callable[[Any, Any], None],
                 horizon: int, substeps: int, skip_sensors: bool, device: Any,
                 groups: int = 1) -> None:
        self.model, self.data, self.step_function = model, data, step_function
        self.forward_function: Callable[[Any, Any], None] = getattr(step_function, "forward",
                                                                    mjw.forward)
        self.horizon, self.substeps, self.skip_sensors = horizon, substeps, skip_sensors
        self.device, self.groups = device, groups
        self.graph: Any = None
        k, nq, nv, nu = data.nworld, model.nq, model.nv, model.nu
        with wp.ScopedDevice(device):
            self._all_worlds = wp.ones(k, dtype=bool)  # reset_data's mask
            self._state0 = wp.zeros((groups, nq + nv), dtype=float)
            self._peak = wp.zeros(len(PEAK_SLOTS), dtype=int)
            self.controls = wp.zeros((k, horizon, nu), dtype=float)
            self.qpos = wp.zeros((k, horizon, nq), dtype=float)
            self.qvel = wp.zeros((k, horizon, nv), dtype=float)
            self.sensordata = wp.zeros((k, horizon, model.nsensordata), dtype=float)
        # Host ends of the graph's copies: the start state in, the buffer peaks out. Pinned, so
        # the copies are nodes of the graph itself and a rollout makes one launch and one sync.
        pinned = device.is_cuda
        self.peak_host = wp.zeros(len(PEAK_SLOTS), dtype=int, device="cpu", pinned=pinned)
        self.state_host = wp.zeros((groups, nq + nv), dtype=float, device="cpu", pinned=pinned)
        self.state_host_np = self.state_host.numpy()  # a view: writes reach the pinned buffer

    def physics_step(self, sensors: bool) -> None:
        """Queue one physics step of all worlds; ``sensors=False`` skips the sensor stages."""
        m = self.model
        if sensors:
            self.step_function(m, self.data)
            return
        # The sensor stages read the flag when they are called, so a captured graph keeps the
        # choice of each substep.
        flags = m.opt.disableflags
        m.opt.disableflags = flags | int(mjw.DisableBit.SENSOR)
        try:
            self.step_function(m, self.data)
        finally:
            m.opt.disableflags = flags

    def _recorded(self, t: int, sub: int) -> bool:
        """Whether the sensors of substep ``sub`` of control step ``t`` are recorded: those
        of the first substep of every control step after the first (they read x_t)."""
        return not self.skip_sensors or (sub == 0 and t > 0)

    def run(self) -> None:
        """Queue one whole rollout kernel by kernel (the current device must be ``device``)."""
        m, d = self.model, self.data
        wp.copy(self._state0, self.state_host)
        mjw.reset_data(m, d, reset=self._all_worlds)
        wp.launch(start_state_kernel, dim=d.nworld, inputs=[self._state0, self.controls],
                  outputs=[d.qpos, d.qvel, d.ctrl])
        self._peak.zero_()
        one_substep = self.substeps == 1
        for t in range(self.horizon):
            for sub in range(self.substeps):
                # Steps whose sensors are not recorded may skip the sensor stages (and the
                # rne_postconstraint that serves them).
                self.physics_step(sensors=self._recorded(t, sub))
                if sub == 0 and t > 0 and not one_substep:
                    wp.launch(record_sensors_kernel, dim=d.nworld,
                              inputs=[d.sensordata, t - 1, self.groups],
                              outputs=[self.sensordata])
            # With one substep the record kernel copies the sensors too (one launch fewer).
            wp.launch(record_kernel, dim=d.nworld,
                      inputs=[d.qpos, d.qvel, d.sensordata, t, t - 1 if one_substep else -1,
                              self.groups, self.controls, d.nacon, d.ncollision, d.nefc,
                              d.overflow, d.solver_niter],
                      outputs=[self.qpos, self.qvel, self.sensordata, d.ctrl, self._peak])
        # The sensors at x_T, the last control held (ctrl keeps it after the last record).
        self.forward_function(m, d)
        wp.launch(record_sensors_kernel, dim=d.nworld,
                  inputs=[d.sensordata, self.horizon - 1, self.groups],
                  outputs=[self.sensordata])
        wp.copy(self.peak_host, self._peak)

    def capture(self) -> None:
        """On CUDA, build every kernel with one eager rollout, then capture one as the graph."""
        self.graph = None
        if not self.device.is_cuda:
            return
        with wp.ScopedDevice(self.device):
            # Kernels are compiled and loaded on first launch, which a capture cannot do.
            self.run()
            wp.synchronize_device(self.device)
            # No garbage collection while capturing: collecting a closed agent's JAX
            # executables unloads their CUDA modules, which a stream capture forbids, and the
            # capture then fails (seen on an H200 when one process built planner after planner).
            collecting = gc.isenabled()
            gc.collect()
            gc.disable()
            try:
                with wp.ScopedCapture(device=self.device) as capture:
                    self.run()
            finally:
                if collecting:
                    gc.enable()
        self.graph = capture.graph

    def launch(self) -> None:
        """Queue one rollout on Warp's stream: replay the graph, or :meth:`run` without one."""
        with wp.ScopedDevice(self.device):
            if self.graph is not None:
                wp.capture_launch(self.graph)
            else:
                self.run()

    def synchronize(self) -> None:
        """Wait for the work queued on Warp's stream."""
        with wp.ScopedDevice(self.device):
            # Only Warp's stream: work JAX has queued on its own streams need not finish here.
            wp.synchronize_stream(self.device)

    def load_controls(self, controls: Any) -> None:
        """Copy (K, T, nu) controls (numpy, or JAX on any device) into :attr:`controls`."""
        if self.controls.size == 0:
            return
        with wp.ScopedDevice(self.device):
            if isinstance(controls, jax.Array) and self._on_device(controls):
                src = jnp.asarray(controls, dtype=jnp.float32)
                # Warp's stream must not read the array before JAX has finished writing it.
                src.block_until_ready()
                # A bare pointer view: no DLPack round trip on every call.
                view: Any = wp.array(ptr=src.unsafe_buffer_pointer(), shape=self.controls.shape,
                                     dtype=float, device=self.device)
                wp.copy(self.controls, view)
            else:
                self.controls.assign(np.ascontiguousarray(np.asarray(controls),
                                                          dtype=np.float32))

    def jax_outputs(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        """New JAX arrays (DLPack, no copy) over :attr:`qpos`, :attr:`qvel`, :attr:`sensordata`."""
        return _to_jax(self.qpos), _to_jax(self.qvel), _to_jax(self.sensordata)

    def shares_outputs(self, arrays: Sequence[Any]) -> bool:
        """Whether ``arrays`` (qpos, qvel, sensordata) are views of the output buffers."""
        buffers = (self.qpos, self.qvel, self.sensordata)
        return all(isinstance(x, jax.Array) and x.unsafe_buffer_pointer() == buf.ptr
                   for x, buf in zip(arrays, buffers, strict=True) if buf.size > 0)

    def _on_device(self, x: jax.Array) -> bool:
        devices = x.devices()
        if len(devices) != 1:
            return False
        (dev,) = devices
        if self.device.is_cuda:
            return dev.platform == "gpu" and dev.id == self.device.ordinal
        return dev.platform == "cpu"

    def close(self) -> None:
        """Drop the graph and the device buffers."""
        self.graph = self.model = self.data = None
        self.controls = self.qpos = self.qvel = self.sensordata = None


def _to_jax(arr: Any) -> jax.Array:
    if arr.size == 0:  # DLPack of an empty buffer is not portable; nothing to share anyway
        return jnp.zeros(arr.shape, dtype=jnp.float32)
    return wp.to_jax(arr)
