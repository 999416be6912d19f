"""What one plan of a sampling planner leaves behind: its diagnostics, and the warm start one
batch slot carries to its next plan."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from mppi_gym.engines import Trajectory

__all__ = ["PlanDiagnostics", "WarmStart"]


@dataclasses.dataclass(frozen=True)
class PlanDiagnostics:
    """What the last plan looked like.

    ``costs``, ``weights`` and ``controls`` are JAX arrays and ``rollouts`` holds what the engine
    returned (NumPy for ``mujoco``, JAX elsewhere), left on their device until ``np.asarray``
    asks for them. They are valid until the next ``act``: engines reuse their output buffers.

    Attributes:
        eta: MPPI's sum of unnormalised weights before the beta update (NaN for a planner
            that has no temperature).
        beta: MPPI's inverse temperature used for this plan (NaN for a planner that has none).
        min_cost: rho = min_k S_k over the finite rollout costs.
        ess: effective sample size 1 / sum w^2.
        plan_time_s: wall-clock seconds of the whole ``act`` call.
        num_finite: rollouts with a finite cost (the others got weight zero).
        num_diverged: rollouts whose simulation diverged (NaN or huge state, or reset by
            MuJoCo); their cost counts as infinite, so they are among those not finite.
        num_rolled: rollouts the engine ran (K, unless a time budget left some out: those
            count as infinite too).
        num_warnings: warnings MuJoCo C raised during the rollout, one per rollout and kind
            (the ``mujoco`` engine; 0 for engines that do not run MuJoCo C). The agent shows
            the first plan's that has any as one ``RuntimeWarning``, then only counts them.
        costs: (K,) rollout costs S.
        weights: (K,) each sample's share of the plan (MPPI: the importance weights).
        controls: (K, T, nu) sampled control sequences V.
        rollouts: the K trajectories (for drawing).
        plan: (T, nu) NumPy array, the plan U* (MPPI: sum_k w_k V_k) clipped to the control range
            (before the shift): ``plan[i]`` is meant for control step i from the observation,
            so ``plan[0]`` is the action returned. The brake action repeated when no rollout
            had a finite cost. A host copy, valid after the next ``act`` too.
    """

    eta: float
    beta: float
    min_cost: float
    ess: float
    plan_time_s: float
    num_finite: int
    num_diverged: int
    num_rolled: int
    num_warnings: int
    costs: Any
    weights: Any
    controls: Any
    rollouts: Trajectory
    plan: np.ndarray


@dataclasses.dataclass(frozen=True)
class WarmStart:
    """What one batch slot carries to its next plan, kept on the device."""

    controls: jax.Array  # (K, T, nu) V for the next call
    state: Any  # the update rule's state for the next call (MPPI: beta, a () array)
