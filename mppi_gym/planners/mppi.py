"""MPPI (the paper's Algorithm 1) as a :class:`SamplingPlanner`: its update rule.

    w_k = exp(-(S_k - min S) / beta) / eta            eta = sum of the unnormalised weights
    U* = sum_k w_k V_k
    beta <- 0.9 beta if eta > eta_max; 1.2 beta if eta < eta_min

The rule's state is beta (a () array). Its settings (the initial beta and the eta band) are
the paper's fields of :class:`MPPIConfig`, so ``MPPISettings`` has none of its own.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from mppi_gym.planners.base import PlanUpdate, SamplingPlanner
from mppi_gym.planners.formulas import importance_weights, update_beta
from mppi_gym.settings import settings

__all__ = ["MPPI", "MPPISettings", "mppi_update"]


@settings
class MPPISettings:
    """MPPI's own settings: none beyond ``MPPIConfig`` (beta, eta_min, eta_max)."""


def mppi_update(costs: jax.Array, controls: jax.Array, beta: jax.Array, eta_min: float,
                eta_max: float) -> PlanUpdate:
    """MPPI's rule: costs S (K,), controls V (K, T, nu), beta () -> plan (T, nu), next beta,
    weights (K,), and the beta and eta of this plan."""
    weights, eta = importance_weights(costs, beta)
    plan = jnp.einsum("k,ktu->tu", weights, controls)
    return PlanUpdate(plan, update_beta(beta, eta, eta_min, eta_max), weights, beta, eta)


class MPPI(SamplingPlanner):
    """The paper's MPPI; see :class:`SamplingPlanner` for the arguments."""

    name = "MPPI"
    Settings = MPPISettings

    def init_state(self, dtype: Any) -> jax.Array:
        return jnp.asarray(self.config.beta, dtype=dtype)

    def update(self, costs: jax.Array, controls: jax.Array, state: Any) -> PlanUpdate:
        return mppi_update(costs, controls, state, self.config.eta_min, self.config.eta_max)
