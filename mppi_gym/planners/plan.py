"""What one plan of a sampling planner leaves behind: its diagnostics (one episode's, or those
of several episodes planned in one call), and the warm start one batch slot carries to its next
plan."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, overload

import jax
import numpy as np

from mppi_gym.engines import Trajectory

__all__ = ["BatchDiagnostics", "PlanDiagnostics", "WarmStart"]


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


class BatchDiagnostics(Sequence[PlanDiagnostics]):
    """The diagnostics of E episodes planned in one call: ``batch[e]`` is episode e's
    :class:`PlanDiagnostics`, built when asked for (the per-episode slices of the device arrays
    cost a dispatch each, so a loop that reads none of them pays nothing).

    Args:
        host: (E, nu + 7 + T nu) what the update sent to the host: each episode's action, its
            scalars (beta, eta, min cost, ESS, numbers of finite, diverged and rolled-out
            samples) and its plan.
        plans: (E, T, nu) the plans as returned (the brake action repeated for an episode
            without a finite rollout).
        plan_time_s: wall-clock seconds of the whole call (all episodes).
        num_warnings: MuJoCo C's warnings in the call's rollouts (all episodes together).
        out: the update's outputs, "costs" and "weights" (E, K).
        controls: (E, K, T, nu) the sampled controls.
        rollouts: the engine's (E K, T, ...) trajectories, episode e's rows e K .. e K + K - 1.
        nu: controls per step.
    """

    def __init__(self, *, host: np.ndarray, plans: np.ndarray, plan_time_s: float,
                 num_warnings: int, out: dict[str, Any], controls: Any, rollouts: Trajectory,
                 nu: int) -> None:
        self._host, self._plans, self._out = host, plans, out
        self._controls, self._rollouts, self._nu = controls, rollouts, nu
        self.plan_time_s, self.num_warnings = plan_time_s, num_warnings

    def __len__(self) -> int:
        return len(self._host)

    @overload
    def __getitem__(self, index: int) -> PlanDiagnostics: ...

    @overload
    def __getitem__(self, index: slice) -> Sequence[PlanDiagnostics]: ...

    def __getitem__(self, index: int | slice) -> PlanDiagnostics | Sequence[PlanDiagnostics]:
        if isinstance(index, slice):
            return [self[i] for i in range(len(self))[index]]
        e = range(len(self))[index]  # IndexError for an episode out of range
        k = self._rollouts.qpos.shape[0] // len(self)
        rows = slice(e * k, (e + 1) * k)
        rollouts = dataclasses.replace(
            self._rollouts, qpos=self._rollouts.qpos[rows], qvel=self._rollouts.qvel[rows],
            sensordata=self._rollouts.sensordata[rows],
            diverged=None if self._rollouts.diverged is None else self._rollouts.diverged[rows],
            rolled=None if self._rollouts.rolled is None else self._rollouts.rolled[rows])
        beta, eta, min_cost, ess, finite, diverged, rolled = self._host[e, self._nu:self._nu + 7]
        return PlanDiagnostics(
            eta=float(eta), beta=float(beta), min_cost=float(min_cost), ess=float(ess),
            plan_time_s=self.plan_time_s, num_finite=int(finite), num_diverged=int(diverged),
            num_rolled=int(rolled), num_warnings=self.num_warnings,
            costs=self._out["costs"][e], weights=self._out["weights"][e],
            controls=self._controls[e], rollouts=rollouts, plan=self._plans[e])
