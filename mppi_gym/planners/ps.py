"""Predictive sampling (Howell et al. 2022) as a :class:`SamplingPlanner`: keep the best sample.

    k* = argmin_k S_k;  U* = V_{k*}

No temperature, no state: the noise around the plan stays the drawn E (sigma of ``MPPIConfig``).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from mppi_gym.planners.base import PlanUpdate, SamplingPlanner
from mppi_gym.settings import settings

__all__ = ["PSSettings", "PredictiveSampling", "best_sample"]


@settings
class PSSettings:
    """Predictive sampling has no settings beyond ``MPPIConfig`` (K, T, sigma, noise)."""


def best_sample(costs: jax.Array, controls: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The lowest-cost sample: costs S (K,), controls V (K, T, nu) -> (plan (T, nu), weights
    (K,)), the weights one-hot on it (all zero when no cost is finite)."""
    finite = jnp.isfinite(costs)
    best = jnp.argmin(jnp.where(finite, costs, jnp.inf))
    weights = jax.nn.one_hot(best, costs.shape[0], dtype=controls.dtype) * finite[best]
    return controls[best], weights


class PredictiveSampling(SamplingPlanner):
    """Predictive sampling; see :class:`SamplingPlanner` for the arguments."""

    name = "PS"
    Settings = PSSettings

    def init_state(self, dtype: Any) -> tuple[()]:
        return ()

    def update(self, costs: jax.Array, controls: jax.Array, state: Any) -> PlanUpdate:
        plan, weights = best_sample(costs, controls)
        return PlanUpdate(plan, state, weights)
