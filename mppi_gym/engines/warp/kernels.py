"""The engine's own Warp kernels: the start state in, and per control step the outputs out.

All run one thread per world. Arrays are float32 (Warp's ``float``); K worlds, T control steps.
With G row groups (episodes planned together) world w is row (w mod G) Kg + w div G of the
(K, T, ...) controls and outputs (Kg = K / G, group-major rows; :func:`world_row`), so world
w of the batched model (variant w mod (G V)) is variant k mod V of its group g
(see ``WarpEngine``); with one group, world w is row w.
"""

from __future__ import annotations

import typing

import warp as wp

__all__ = ["record_kernel", "record_sensors_kernel", "start_state_kernel", "world_row"]


@wp.func
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def world_row(world: int, nworld: int, groups: int):
    """The row of the (K, T, ...) buffers that world ``world`` reads and writes."""
    return (world % groups) * (nworld // groups) + world // groups


@wp.kernel
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def start_state_kernel(
    state0: wp.array2d[float],
    controls: wp.array3d[float],
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    ctrl: wp.array2d[float],
):
    """Every world starts at its group's state0 row (G, nq + nv) = [qpos, qvel] with its
    row's controls[:, 0] (K, T, nu)."""
    world = wp.tid()
    groups = state0.shape[0]
    group = world % groups
    row = world_row(world, qpos.shape[0], groups)
    nq = qpos.shape[1]
    for i in range(nq):
        qpos[world, i] = state0[group, i]
    for i in range(qvel.shape[1]):
        qvel[world, i] = state0[group, nq + i]
    for j in range(ctrl.shape[1]):
        ctrl[world, j] = controls[row, 0, j]


@wp.kernel
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def record_kernel(
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    sensordata: wp.array2d[float],
    t: int,
    sensor_slot: int,
    groups: int,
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
    """Record control step t's state into the (K, T, ...) outputs, the sensors into row
    ``sensor_slot`` (none if negative), track the buffer peaks, load ctrl t + 1.

    The sensors in ``sensordata`` are those of the physics step just taken, computed before it
    integrated: with one substep they read the state the previous control produced, so they
    belong to row t - 1. One launch per control step does all the engine's own work between
    physics steps: each launch costs a few microseconds however little it does.
    """
    world = wp.tid()
    row = world_row(world, qpos.shape[0], groups)
    for i in range(qpos.shape[1]):
        qpos_out[row, t, i] = qpos[world, i]
    for i in range(qvel.shape[1]):
        qvel_out[row, t, i] = qvel[world, i]
    if sensor_slot >= 0:
        for i in range(sensordata.shape[1]):
            sensordata_out[row, sensor_slot, i] = sensordata[world, i]
    if t + 1 < controls.shape[1]:
        for j in range(ctrl.shape[1]):
            ctrl[world, j] = controls[row, t + 1, j]
    # peak: diagnostics.PEAK_SLOTS. The overflow bits stay set until reset_data, so they cover
    # every physics step; the counts are those of the step just taken.
    wp.atomic_max(peak, 2, nefc[world])
    wp.atomic_or(peak, 3, overflow[world])
    wp.atomic_max(peak, 4, solver_niter[world])
    wp.atomic_add(peak, 5, solver_niter[world])
    if world == 0:  # nacon and ncollision count all worlds together
        wp.atomic_max(peak, 0, nacon[0])
        wp.atomic_max(peak, 1, ncollision[0])


@wp.kernel
@typing.no_type_check  # Warp's kernel language, not Python: its stubs do not model it
def record_sensors_kernel(
    sensordata: wp.array2d[float],
    slot: int,
    groups: int,
    sensordata_out: wp.array3d[float],
):
    """Copy every world's sensors into step ``slot`` of its row of the (K, T, nsensordata)
    output."""
    world = wp.tid()
    row = world_row(world, sensordata.shape[0], groups)
    for i in range(sensordata.shape[1]):
        sensordata_out[row, slot, i] = sensordata[world, i]
