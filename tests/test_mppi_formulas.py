"""The paper's MPPI formulas against hand computations."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from mppi_gym.agents.sampling import halton_normal, halton_splines, sample_noise
from mppi_gym.planners import formulas as mppi


def test_discounted_cost_matches_hand_sum():
    costs = jnp.array([[1.0, 2.0, 3.0], [0.0, 0.0, 4.0]])
    got = np.asarray(mppi.discounted_cost(costs, 0.5))
    np.testing.assert_allclose(got, [1 + 0.5 * 2 + 0.25 * 3, 0.25 * 4], rtol=1e-6)


def test_weights_subtract_the_minimum_and_normalise():
    costs = jnp.array([3.0, 1.0, 2.0])
    weights, eta = mppi.importance_weights(costs, jnp.asarray(0.5))
    raw = np.exp(-np.array([2.0, 0.0, 1.0]) / 0.5)  # exp(-(S - min S) / beta)
    np.testing.assert_allclose(float(eta), raw.sum(), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(weights), raw / raw.sum(), rtol=1e-6)
    assert math.isclose(float(jnp.sum(weights)), 1.0, rel_tol=1e-6)


def test_weights_survive_huge_costs():
    # Without subtracting the minimum, exp(-1e6) underflows to zero for every sample.
    weights, eta = mppi.importance_weights(jnp.array([1e6, 1e6 + 1.0]), jnp.asarray(1.0))
    first = 1 / (1 + math.e**-1)
    np.testing.assert_allclose(np.asarray(weights), [first, 1 - first], rtol=1e-5)
    assert float(eta) >= 1.0


def test_nonfinite_costs_get_zero_weight():
    weights, _eta = mppi.importance_weights(jnp.array([np.nan, 1.0, np.inf, 2.0]), jnp.asarray(1.0))
    w = np.asarray(weights)
    assert w[0] == 0 and w[2] == 0
    np.testing.assert_allclose(w[[1, 3]], np.array([1.0, math.e**-1]) / (1 + math.e**-1), rtol=1e-6)
    all_bad, eta_bad = mppi.importance_weights(jnp.array([np.nan, np.inf]), jnp.asarray(1.0))
    assert float(eta_bad) == 0.0 and not np.any(np.asarray(all_bad))


@pytest.mark.parametrize(
    ("eta", "expected"), [(12.0, 0.9 * 2.0), (3.0, 1.2 * 2.0), (7.0, 2.0), (5.0, 2.0), (10.0, 2.0)]
)
def test_beta_rule(eta, expected):
    got = mppi.update_beta(jnp.asarray(2.0), jnp.asarray(eta), 5.0, 10.0)
    assert math.isclose(float(got), expected, rel_tol=1e-6)


def test_time_shift_repeats_the_last_input():
    plan = jnp.array([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0]])
    np.testing.assert_array_equal(np.asarray(mppi.time_shift(plan)),
                                  [[1.0, 11.0], [2.0, 12.0], [2.0, 12.0]])


def test_perturb_clips_and_sets_the_brake_sample():
    plan = jnp.full((4, 2), 0.8)
    noise = jnp.stack([jnp.zeros((4, 2)), jnp.ones((4, 2)), -jnp.ones((4, 2)) * 3])
    v = np.asarray(mppi.perturb(plan, noise, jnp.array([-1.0, -1.0]), jnp.array([1.0, 1.0]),
                                brake_index=1))
    np.testing.assert_allclose(v[0], 0.8)          # mean sample: the plan itself
    np.testing.assert_allclose(v[1], 0.0)          # brake sample: all zero
    np.testing.assert_allclose(v[2], -1.0)         # 0.8 - 3 clipped to the lower bound
    # With a range that excludes zero, the brake sample is the nearest admissible input.
    v2 = np.asarray(mppi.perturb(plan, noise, jnp.array([0.5, 0.5]), jnp.array([1.0, 1.0]), 1))
    np.testing.assert_allclose(v2[1], 0.5)


def test_weighted_mean_and_ess():
    weights = jnp.array([0.5, 0.5, 0.0])
    assert math.isclose(float(mppi.effective_sample_size(weights)), 2.0, rel_tol=1e-6)
    assert math.isclose(float(mppi.effective_sample_size(jnp.ones(4) / 4)), 4.0, rel_tol=1e-6)


def test_halton_splines_are_deterministic_smooth_and_shaped():
    a = halton_splines(64, 16, 3, knots=4, seed=7)
    b = halton_splines(64, 16, 3, knots=4, seed=7)
    c = halton_splines(64, 16, 3, knots=4, seed=8)
    assert a.shape == (64, 16, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    # The spline interpolates the Halton-normal knots at t = 0, 5, 10, 15.
    knots = halton_normal(64, 4 * 3, seed=7).reshape(64, 4, 3)
    np.testing.assert_allclose(a[:, [0, 5, 10, 15]], knots, atol=1e-9)
    # Smoother than white noise: successive differences are far smaller.
    white = np.random.default_rng(0).standard_normal((64, 16, 3))
    assert np.abs(np.diff(a, axis=1)).mean() < 0.5 * np.abs(np.diff(white, axis=1)).mean()


def test_halton_normal_is_roughly_standard_normal():
    x = halton_normal(4096, 2, seed=0)
    assert abs(x.mean()) < 0.02 and abs(x.std() - 1.0) < 0.03


def test_sample_noise_scales_per_dimension():
    e = sample_noise("gaussian", 2000, 4, np.array([0.1, 2.0]), seed=0)
    np.testing.assert_allclose(e.reshape(-1, 2).std(0), [0.1, 2.0], rtol=0.05)
    with pytest.raises(ValueError, match="unknown noise kind"):
        sample_noise("uniform", 4, 4, np.ones(1))  # type: ignore[arg-type]
