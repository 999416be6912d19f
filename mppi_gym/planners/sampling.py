"""Noise for MPPI, drawn once at the start as the paper does (no covariance update).

Halton splines (STORM, Bhardwaj et al. 2022; used by the paper): low-discrepancy Halton points
are mapped to standard-normal knot values, a B-spline is fitted through the knots of each sample
and evaluated at the T control steps. The result is smooth noise that covers the space evenly.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.special import erfinv
from scipy.stats import qmc

from mppi_gym.settings import NoiseKind


def halton_normal(num: int, dim: int, seed: int) -> np.ndarray:
    """(num, dim) standard-normal values from a scrambled Halton sequence (inverse CDF)."""
    points = qmc.Halton(d=dim, scramble=True, seed=seed).random(num)
    # Keep strictly inside (0, 1): erfinv(+-1) is infinite.
    points = np.clip(points, 1e-6, 1.0 - 1e-6)
    return np.sqrt(2.0) * erfinv(2.0 * points - 1.0)


def halton_splines(
    num_samples: int, horizon: int, nu: int, knots: int, seed: int, degree: int = 3
) -> np.ndarray:
    """(K, T, nu) unit-scale Halton-spline noise.

    Each sample has ``knots`` Halton-normal values per control dimension at evenly spaced times
    over the horizon; a B-spline of ``degree`` (at most knots - 1) interpolates them and is
    evaluated at t = 0..T-1.
    """
    if knots < 2:
        raise ValueError(f"a spline needs at least 2 knots, got {knots}")
    values = halton_normal(num_samples, knots * nu, seed).reshape(num_samples, knots, nu)
    if horizon == 1:
        return values[:, :1, :]
    knot_times = np.linspace(0.0, horizon - 1, knots)
    spline = make_interp_spline(knot_times, values, k=min(degree, knots - 1), axis=1)
    return np.asarray(spline(np.arange(horizon)))


def gaussian(num_samples: int, horizon: int, nu: int, seed: int) -> np.ndarray:
    """(K, T, nu) i.i.d. standard-normal noise."""
    return np.random.default_rng(seed).standard_normal((num_samples, horizon, nu))


def sample_noise(
    kind: NoiseKind,
    num_samples: int,
    horizon: int,
    sigma: np.ndarray,
    *,
    knots: int = 4,
    seed: int = 0,
) -> np.ndarray:
    """(K, T, nu) noise E scaled per control dimension by ``sigma`` (nu,)."""
    sigma = np.asarray(sigma, dtype=float)
    nu = sigma.shape[0]
    if kind == "halton":
        unit = halton_splines(num_samples, horizon, nu, knots, seed)
    elif kind == "gaussian":
        unit = gaussian(num_samples, horizon, nu, seed)
    else:
        raise ValueError(f"unknown noise kind {kind!r}; choose 'halton' or 'gaussian'")
    return unit * sigma
