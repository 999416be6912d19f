"""How full MuJoCo Warp's contact and constraint buffers got, and the error when they overflowed.

The engine's record kernel tracks six peaks over a rollout in one int buffer (:data:`PEAK_SLOTS`);
:func:`read_usage` turns them into a :class:`BufferUsage`, and :func:`overflow_message` says, for a
rollout that dropped contacts or constraints, which buffer to enlarge and to what.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco_warp as mjw
import numpy as np

__all__ = [
    "FATAL_OVERFLOW",
    "PEAK_SLOTS",
    "BufferUsage",
    "WarpOverflowError",
    "overflow_message",
    "read_usage",
]

# The engine's peak buffer, in the order the record kernel (.kernels) writes it: most contacts
# and broadphase pairs of all worlds, most constraint rows of one world, the OR of the overflow
# bits, most solver iterations of one world and their sum over worlds and control steps.
PEAK_SLOTS = ("contacts", "collisions", "constraint_rows", "overflow", "solver_iterations_max",
              "solver_iterations_sum")

# Overflow bits that mean dropped contacts or constraints, i.e. wrong physics. The solver's
# ITERATIONS / LS_ITERATIONS bits only say that it stopped at opt.iterations, as MuJoCo C does;
# BADQACC (a NaN, inf or huge qacc) is a diverged world, which the planner tells from its states
# and weights zero, as it does for MuJoCo C's resets.
FATAL_OVERFLOW = int(mjw.OverflowType.ALL) & ~int(
    mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS | mjw.OverflowType.BADQACC
)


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


def read_usage(peaks: np.ndarray, naconmax: int, njmax: int, samples: int) -> BufferUsage:
    """The :class:`BufferUsage` of a rollout's (6,) peak buffer (:data:`PEAK_SLOTS`).

    ``samples``: world-steps the iteration sum covers (K x T: one sample per control step).
    """
    contacts, collisions, rows, bits, niter_max, niter_sum = (int(x) for x in peaks)
    return BufferUsage(contacts, collisions, rows, naconmax, njmax, bits, niter_max,
                       niter_sum / samples)


def overflow_message(usage: BufferUsage, nconmax: int, num_worlds: int) -> str | None:
    """What overflowed and the setting that fixes it, or None when nothing was dropped."""
    fatal = usage.overflow & FATAL_OVERFLOW
    if not fatal:
        return None
    flags = mjw.OverflowType
    names = [f.name for f in flags
             if f.value and f.value & (f.value - 1) == 0 and fatal & f.value]
    head = (f"MuJoCo Warp overflowed its buffers in this rollout ({', '.join(names)}), so "
            "contacts or constraints were dropped and the physics is wrong. ")
    if fatal & (flags.BROADPHASE | flags.NARROWPHASE | flags.CCD):
        need = max(usage.contacts, usage.collisions)
        suggest = max(nconmax + 1, math.ceil(1.5 * need / num_worlds))
        return (head + f"Up to {usage.contacts} contacts ({usage.collisions} candidate pairs) at "
                f"one step in all {num_worlds} worlds, but the pool holds naconmax = nconmax x K "
                f"= {nconmax} x {num_worlds} = {usage.naconmax}. Build the engine with a larger "
                f"nconmax, e.g. settings=WarpSettings(nconmax={suggest}) (keep your other "
                "fields: dataclasses.replace(settings, nconmax=...)).")
    if fatal & flags.NEFC:
        suggest = max(usage.njmax + 1, math.ceil(1.5 * usage.constraint_rows))
        return (head + f"A world needed {usage.constraint_rows} constraint rows but njmax = "
                f"{usage.njmax} per world. Build the engine with a larger njmax, e.g. "
                f"settings=WarpSettings(njmax={suggest}) (keep your other fields: "
                "dataclasses.replace(settings, njmax=...)).")
    return (head + f"(nconmax = {nconmax}, njmax = {usage.njmax} per world.) See "
            "mujoco_warp.OverflowType for the buffer each flag names; a larger nconmax also "
            "raises the CCD buffers (naccdmax).")
