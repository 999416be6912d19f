"""The paper's MPPI update as pure functions of arrays (tested against hand computations).

    S_k = sum_t gamma^t c_{k,t}                       discounted_cost
    w_k = exp(-(S_k - min S) / beta) / eta            importance_weights
    beta <- 0.9 beta if eta > eta_max; 1.2 beta if eta < eta_min      update_beta
    V = clip(U + E), one all-zero brake sample        perturb
    U <- [u_1, ..., u_{T-1}, u_{T-1}]                 time_shift
    S_k = inf where rollout k diverged                rollout_diverged
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["discounted_cost", "effective_sample_size", "importance_weights", "perturb",
           "rollout_diverged", "time_shift", "update_beta"]


def discounted_cost(costs: jax.Array, gamma: float) -> jax.Array:
    """S_k = sum_t gamma^t c_{k,t}: (K, T) per-step costs -> (K,) rollout costs."""
    discount = gamma ** jnp.arange(costs.shape[-1], dtype=costs.dtype)
    return jnp.sum(costs * discount, axis=-1)


def importance_weights(costs: jax.Array, beta: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Weights w (K,) summing to one and eta, from rollout costs S (K,).

    w_k = exp(-(S_k - rho) / beta) / eta with rho = min_k S_k. A rollout whose cost is NaN or
    infinite gets weight zero; if no rollout is finite, w is all zero and eta is zero.
    """
    finite = jnp.isfinite(costs)
    rho = jnp.min(jnp.where(finite, costs, jnp.inf))
    unnormalised = jnp.where(finite, jnp.exp(-(jnp.where(finite, costs, rho) - rho) / beta), 0.0)
    eta = jnp.sum(unnormalised)
    weights = jnp.where(eta > 0, unnormalised / jnp.where(eta > 0, eta, 1.0), 0.0)
    return weights, eta


def update_beta(beta: jax.Array, eta: jax.Array, eta_min: float, eta_max: float) -> jax.Array:
    """beta <- 0.9 beta if eta > eta_max; 1.2 beta if eta < eta_min; else unchanged."""
    return jnp.where(eta > eta_max, 0.9 * beta, jnp.where(eta < eta_min, 1.2 * beta, beta))


def time_shift(plan: jax.Array) -> jax.Array:
    """[u_1, ..., u_{T-1}, u_{T-1}] from a (T, nu) plan [u_0, ..., u_{T-1}]."""
    return jnp.concatenate([plan[1:], plan[-1:]], axis=0)


def perturb(
    plan: jax.Array,
    noise: jax.Array,
    low: jax.Array,
    high: jax.Array,
    brake_index: int | tuple[int, ...] | None,
) -> jax.Array:
    """V = clip(U + E) (K, T, nu); sample ``brake_index`` (if any: one index, or a tuple of
    them) is the all-zero sequence."""
    controls = jnp.clip(plan[None] + noise, low, high)
    if brake_index is not None:
        # A tuple names rows, not one entry per axis.
        rows = np.asarray(brake_index) if isinstance(brake_index, tuple) else brake_index
        controls = controls.at[rows].set(jnp.clip(jnp.zeros_like(plan), low, high))
    return controls


def effective_sample_size(weights: jax.Array) -> jax.Array:
    """1 / sum_k w_k^2: how many samples carry the update (1..K)."""
    return 1.0 / jnp.maximum(jnp.sum(weights**2), 1e-30)


def rollout_diverged(qpos: jax.Array, qvel: jax.Array, bound: float,
                     flagged: jax.Array | None = None) -> jax.Array:
    """(K,) bool: rollouts whose state left the finite bounds, or that the engine flagged.

    Args:
        qpos: (K, T, nq) and qvel: (K, T, nv) states of the rollouts.
        bound: largest magnitude a qpos or qvel entry may take.
        flagged: (K,) bool from the engine (``Trajectory.diverged``), or None.

    A diverged rollout's cost says nothing about its controls (NaN, or the calm state MuJoCo
    resets an unstable simulation to), so the agent gives it weight zero.
    """
    def out_of_bounds(x: jax.Array) -> jax.Array:
        x = x.reshape(x.shape[0], -1)
        return jnp.any(~jnp.isfinite(x) | (jnp.abs(x) > bound), axis=1)

    diverged = out_of_bounds(qpos) | out_of_bounds(qvel)
    return diverged if flagged is None else diverged | flagged
