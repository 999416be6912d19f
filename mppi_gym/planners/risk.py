"""Risk-aware MPPI as a :class:`SamplingPlanner`: each control sequence is rolled out on every
one of the V randomized model variants, and its cost aggregated over them before the weights.

    K = S sequences x V variants; sample k = s V + v is sequence s on variant v (k mod V = v)
    R_s = mean_v, CVaR_alpha over v, or max_v of S_{sV+v}
    w_s = exp(-(R_s - min R) / beta) / eta;  U* = sum_s w_s V_s;  beta as MPPI's

CVaR(alpha) is the mean of the worst ceil(alpha V) variants' costs (alpha = 1: the mean). The
noise is drawn for S sequences and repeated V times; the mean and brake samples are whole
sequences (samples 0..V-1 and the next V).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.planners.base import PlanUpdate, SamplingPlanner
from mppi_gym.planners.formulas import importance_weights, update_beta
from mppi_gym.planners.sampling import sample_noise
from mppi_gym.settings import MPPIConfig, settings

__all__ = ["RiskAwareMPPI", "RiskSettings", "aggregate_costs"]

Risk = Literal["mean", "cvar", "worst"]


@settings
class RiskSettings:
    """Risk-aware MPPI's settings.

    Attributes:
        risk: how a sequence's V costs become one: ``"mean"``, ``"cvar"`` or ``"worst"``.
        alpha: CVaR's share of the worst variants, in (0, 1].
    """

    risk: Risk = "cvar"
    alpha: float = 0.25

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha must lie in (0, 1], got {self.alpha}")


def aggregate_costs(costs: jax.Array, num_variants: int, risk: Risk, alpha: float) -> jax.Array:
    """(K,) costs, sample s V + v = sequence s on variant v -> (S,) one cost per sequence.

    An infinite (or NaN) cost on any variant counted makes the sequence's infinite (or NaN).
    """
    per_variant = costs.reshape(-1, num_variants)  # (S, V)
    if risk == "mean":
        return jnp.mean(per_variant, axis=1)
    if risk == "worst":
        return jnp.max(per_variant, axis=1)
    worst_first = -jnp.sort(-per_variant, axis=1)
    return jnp.mean(worst_first[:, :math.ceil(alpha * num_variants)], axis=1)


class RiskAwareMPPI(SamplingPlanner):
    """Risk-aware MPPI; see :class:`SamplingPlanner` for the arguments
    (``planner_settings``: :class:`RiskSettings`). K must be a multiple of V."""

    name = "risk-aware MPPI"
    Settings = RiskSettings

    def _check_config(self, config: MPPIConfig) -> None:
        k, v = config.num_samples, config.num_variants
        special = int(config.mean_sample) + int(config.brake_sample)
        if k % v or k // v <= special:
            raise ValueError(f"risk-aware MPPI rolls out each sequence on all V={v} variants: "
                             f"num_samples={k} must be a multiple of num_variants, with more "
                             f"than {special} sequences (K / V)")
        if config.eta_max > k // v:
            raise ValueError(f"eta_max={config.eta_max} exceeds the {k // v} sequences (K / V) "
                             "the weights are over: beta would grow without bound")

    def _draw_noise(self, seed: int) -> jax.Array:
        cfg = self.config
        noise = sample_noise(cfg.noise, cfg.num_samples // cfg.num_variants, cfg.horizon,
                             self.sigma, knots=cfg.knots, seed=seed)
        if cfg.mean_sample:
            noise[0] = 0.0
        # Sequence s on samples s V .. s V + V - 1: variants 0..V-1 (the engines' k mod V).
        return jnp.asarray(np.repeat(noise, cfg.num_variants, axis=0))

    def _brake_rows(self) -> tuple[int, ...] | None:
        cfg = self.config
        if not cfg.brake_sample:
            return None
        first = cfg.num_variants if cfg.mean_sample else 0
        return tuple(range(first, first + cfg.num_variants))

    def init_state(self, dtype: Any) -> jax.Array:
        return jnp.asarray(self.config.beta, dtype=dtype)

    def update(self, costs: jax.Array, controls: jax.Array, state: Any) -> PlanUpdate:
        cfg, s = self.config, self.planner_settings
        v = cfg.num_variants
        sequence_costs = aggregate_costs(costs, v, s.risk, s.alpha)
        weights, eta = importance_weights(sequence_costs, state)  # (S,)
        plan = jnp.einsum("s,stu->tu", weights, controls[::v])
        # Each copy of a sequence carries an equal share: sum_k w_k V_k is the same plan.
        sample_weights = jnp.repeat(weights / v, v)
        return PlanUpdate(plan, update_beta(state, eta, cfg.eta_min, cfg.eta_max),
                          sample_weights, state, eta)
