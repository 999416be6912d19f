"""Annealed MPPI in the style of DIAL-MPC (Xue et al. 2024) as a :class:`SamplingPlanner`.

Several rounds of sampling per control step, each around the previous round's plan, with a
noise scale that shrinks over the rounds and grows along the horizon (the near steps were
already refined by the previous control steps)::

    s_{i,t} = exp(-i / (iteration_decay * N) - (T - 1 - t) / (horizon_decay * T))
    round i = 0..N-1: V = clip(U + s_i * E);  U <- MPPI's sum_k w_k V_k;  then the shift

The rule is MPPI's (its state: beta, adapted every round); only the schedule is this file's.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.planners.base import PlanUpdate, SamplingPlanner
from mppi_gym.planners.mppi import mppi_update
from mppi_gym.settings import MPPIConfig, settings

__all__ = ["AnnealedMPPI", "AnnealedSettings", "annealing_scale"]


@settings
class AnnealedSettings:
    """Annealing settings.

    Attributes:
        iterations: N rounds of rollout and update per control step (>= 1).
        iteration_decay: how slowly the scale shrinks over the rounds (> 0; smaller: faster).
        horizon_decay: how slowly it shrinks towards the first step of the plan (> 0).
    """

    iterations: int = 3
    iteration_decay: float = 1.0
    horizon_decay: float = 1.0

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {self.iterations}")
        for name in ("iteration_decay", "horizon_decay"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")


def annealing_scale(iteration: int, iterations: int, horizon: int, iteration_decay: float,
                    horizon_decay: float) -> jax.Array:
    """(T, 1) noise factor s_{i,t} of round ``iteration`` (0..N-1); 1 at round 0's last step."""
    t = jnp.arange(horizon, dtype=jnp.float32)
    exponent = (-iteration / (iteration_decay * iterations)
                - (horizon - 1 - t) / (horizon_decay * horizon))
    return jnp.exp(exponent)[:, None]


class AnnealedMPPI(SamplingPlanner):
    """DIAL-MPC-style annealed MPPI; see :class:`SamplingPlanner` for the arguments
    (``planner_settings``: :class:`AnnealedSettings`)."""

    name = "annealed MPPI"
    Settings = AnnealedSettings

    def _check_config(self, config: MPPIConfig) -> None:
        self.iterations = self.planner_settings.iterations

    def init_state(self, dtype: Any) -> jax.Array:
        return jnp.asarray(self.config.beta, dtype=dtype)

    def update(self, costs: jax.Array, controls: jax.Array, state: Any) -> PlanUpdate:
        return mppi_update(costs, controls, state, self.config.eta_min, self.config.eta_max)

    def noise_scale(self, state: Any, iteration: int) -> jax.Array:
        s = self.planner_settings
        return annealing_scale(iteration, s.iterations, self.config.horizon,
                               s.iteration_decay, s.horizon_decay).astype(state.dtype)
