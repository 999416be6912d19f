"""How a sampling planner's update after the rollout is compiled: :func:`jit_update`."""

from __future__ import annotations

from typing import Any

import jax

__all__ = ["UPDATE_OUTPUTS", "jit_update"]


# What the jitted update returns (see SamplingPlanner._update_fn); "host" is what act reads,
# "next_state" the update rule's state (any pytree) for the next call.
UPDATE_OUTPUTS = ("host", "next_controls", "next_state", "costs", "weights")


def jit_update(fn: Any, device: jax.Device, pinned: bool | None = None,
               command_buffers: bool = True) -> Any:
    """``fn`` (returning a dict of :data:`UPDATE_OUTPUTS`) jitted to run on ``device``.

    With ``pinned`` (default: on a GPU that has pinned host memory), the small ``"host"``
    output is written by the computation itself into pinned host memory, and the rest stays on
    the device: a separate device-to-host transfer of a dozen floats after the update costs
    several times the update itself, a few percent of an iteration at ~100 Hz.
    ``command_buffers=False`` compiles this one function without XLA's CUDA graphs
    (``xla_gpu_enable_command_buffer``), which XLA must update whenever an input buffer moves.
    """
    kinds = {m.kind for m in device.addressable_memories()}
    if pinned is None:
        pinned = device.platform == "gpu" and "pinned_host" in kinds
    # Passed only when set: older JAX releases have no compiler_options argument.
    options: dict[str, Any] = {} if command_buffers else {
        "compiler_options": {"xla_gpu_enable_command_buffer": ""}}
    if not pinned:
        return jax.jit(fn, **options)
    if "pinned_host" not in kinds:
        raise ValueError(f"device {device} has no pinned host memory (memories: "
                         f"{sorted(kinds)}); pass pinned=False")
    from jax.sharding import SingleDeviceSharding

    on_device = SingleDeviceSharding(device)
    to_host = SingleDeviceSharding(device, memory_kind="pinned_host")
    return jax.jit(fn, out_shardings={name: to_host if name == "host" else on_device
                                      for name in UPDATE_OUTPUTS}, **options)
