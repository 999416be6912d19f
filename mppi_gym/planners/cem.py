"""The cross-entropy method as a :class:`SamplingPlanner`: refit a Gaussian to the elites.

    E_k = the n lowest-cost samples (n = num_elites, or elite_fraction * K)
    U* = mean of the elites                           (T, nu)
    std <- max(smoothing * std + (1 - smoothing) * std of the elites, std_min)
    next samples: clip(shift(U*) + shift(std) * E / sigma)

The rule's state is std (T, nu), starting at ``MPPIConfig.sigma``; the drawn unit noise E /
sigma is reused, only its scale changes.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.planners.base import PlanUpdate, SamplingPlanner
from mppi_gym.planners.formulas import time_shift
from mppi_gym.settings import MPPIConfig, settings

__all__ = ["CEM", "CEMSettings", "elite_fit"]


@settings
class CEMSettings:
    """Cross-entropy settings.

    Attributes:
        elite_fraction: share of the K samples refitted to, in (0, 1].
        num_elites: the number of elites instead (1..K); None: ``elite_fraction * K``.
        std_min: floor of the std (control units, >= 0): without one, CEM stops exploring.
        smoothing: weight of the old std in the new, in [0, 1). A std refitted to one step's
            elites alone falls at once to the spread of a few nearby samples, and the plan
            stops exploring before it reaches a contact (the runs behind 0.8:
            benchmarks/NOTES.md, "CEM's std smoothing").
    """

    elite_fraction: float = 0.1
    num_elites: int | None = None
    std_min: float = 0.05
    smoothing: float = 0.8

    def __post_init__(self) -> None:
        if not 0.0 < self.elite_fraction <= 1.0:
            raise ValueError(f"elite_fraction must lie in (0, 1], got {self.elite_fraction}")
        if self.num_elites is not None and self.num_elites < 1:
            raise ValueError(f"num_elites must be >= 1 or None, got {self.num_elites}")
        if not (np.isfinite(self.std_min) and self.std_min >= 0.0):
            raise ValueError(f"std_min must be finite and >= 0, got {self.std_min}")
        if not 0.0 <= self.smoothing < 1.0:
            raise ValueError(f"smoothing must lie in [0, 1), got {self.smoothing}")

    def elites(self, num_samples: int) -> int:
        """n, the number of elites among ``num_samples``."""
        if self.num_elites is not None:
            if self.num_elites > num_samples:
                raise ValueError(f"num_elites={self.num_elites} exceeds num_samples="
                                 f"{num_samples}")
            return self.num_elites
        return max(1, round(self.elite_fraction * num_samples))


def elite_fit(costs: jax.Array, controls: jax.Array, num_elites: int
              ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Mean (T, nu), std (T, nu) and weights (K,) of the ``num_elites`` lowest-cost samples.

    costs S (K,), controls V (K, T, nu). An elite with an infinite cost is left out (weight
    zero); with none finite, mean, std and weights are zero.
    """
    _, index = jax.lax.top_k(-jnp.where(jnp.isfinite(costs), costs, jnp.inf), num_elites)
    chosen = jnp.zeros(costs.shape[0], bool).at[index].set(True) & jnp.isfinite(costs)
    count = jnp.sum(chosen)
    weights = jnp.where(chosen, 1.0 / jnp.maximum(count, 1), 0.0).astype(controls.dtype)
    mean = jnp.einsum("k,ktu->tu", weights, controls)
    var = jnp.einsum("k,ktu->tu", weights, (controls - mean) ** 2)
    return mean, jnp.sqrt(var), weights


class CEM(SamplingPlanner):
    """The cross-entropy method; see :class:`SamplingPlanner` for the arguments
    (``planner_settings``: :class:`CEMSettings`)."""

    name = "CEM"
    Settings = CEMSettings

    def _check_config(self, config: MPPIConfig) -> None:
        self._num_elites = self.planner_settings.elites(config.num_samples)

    def init_state(self, dtype: Any) -> jax.Array:
        return jnp.broadcast_to(jnp.asarray(self.sigma, dtype),
                                (self.config.horizon, self.nu))

    def update(self, costs: jax.Array, controls: jax.Array, state: Any) -> PlanUpdate:
        s = self.planner_settings
        mean, std, weights = elite_fit(costs, controls, self._num_elites)
        std = jnp.maximum(s.smoothing * state + (1.0 - s.smoothing) * std, s.std_min)
        # One round per control step: the std, like the plan, moves one step along.
        return PlanUpdate(mean, time_shift(std), weights)

    def noise_scale(self, state: Any, iteration: int) -> jax.Array:
        return state / jnp.asarray(self.sigma, state.dtype)
