"""The MPPI planner's sampling settings."""

from __future__ import annotations

from typing import Literal

import numpy as np

from mppi_gym.settings.checks import settings

NoiseKind = Literal["halton", "gaussian"]


@settings
class MPPIConfig:
    """MPPI settings; every task ships its defaults (``Task.default_mppi``).

    Attributes:
        num_samples: K rollouts per control step.
        horizon: T control steps per rollout.
        sigma: noise standard deviation, one value or one per control dimension (control units),
            each > 0 (a zero sigma never explores: that control would stay at zero forever).
        gamma: discount of the per-step cost over the horizon, in (0, 1].
        beta: initial inverse temperature (adapted each step from eta).
        eta_min, eta_max: bounds on eta, the sum of unnormalised weights (paper: 5 < eta < 10).
        noise: ``"halton"`` (Halton splines, the paper's) or ``"gaussian"``.
        knots: spline knots over the horizon for Halton noise.
        num_variants: V randomized model variants (V <= K); rollout k uses variant k mod V.
        mean_sample: keep one sample with zero noise (the warm start itself).
        brake_sample: keep one all-zero control sequence (stop / zero torque).
        seed: seeds the noise and the variants; a non-negative int (NumPy's seed range).
        state_bound: a rollout whose |qpos| or |qvel| exceeds this anywhere (or is NaN) has
            diverged and gets weight zero; default MuJoCo's mjMAXVAL, beyond which MuJoCo C
            itself resets an unstable simulation.
    """

    num_samples: int = 256
    horizon: int = 16
    sigma: float | tuple[float, ...] = 0.5
    gamma: float = 1.0
    beta: float = 1.0
    eta_min: float = 5.0
    eta_max: float = 10.0
    noise: NoiseKind = "halton"
    knots: int = 4
    num_variants: int = 8
    mean_sample: bool = True
    brake_sample: bool = True
    seed: int = 0
    state_bound: float = 1e10

    def __post_init__(self) -> None:
        if self.num_samples < 1:
            raise ValueError(f"num_samples (K) must be >= 1, got {self.num_samples}")
        if self.horizon < 1:
            raise ValueError(f"horizon (T) must be >= 1, got {self.horizon}")
        sigma = np.atleast_1d(np.asarray(self.sigma, dtype=float))
        # sigma = 0 makes every sample equal to the warm start, which starts at zero: the
        # planner would return zero forever without a word.
        if sigma.size == 0 or not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
            raise ValueError(f"sigma must be finite and > 0 (one value or one per control), "
                             f"got {self.sigma}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in (0, 1], got {self.gamma}")
        if not (np.isfinite(self.beta) and self.beta > 0):
            raise ValueError(f"beta must be > 0, got {self.beta}")
        if not 0.0 < self.eta_min < self.eta_max:
            raise ValueError(
                f"eta bounds must satisfy 0 < eta_min < eta_max, got eta_min={self.eta_min}, "
                f"eta_max={self.eta_max}"
            )
        if self.eta_max > self.num_samples:
            raise ValueError(f"eta_max={self.eta_max} exceeds num_samples={self.num_samples}: "
                             "eta is at most K, so beta would grow without bound")
        if self.knots < 2:
            raise ValueError(f"knots must be >= 2, got {self.knots}")
        if not 1 <= self.num_variants <= self.num_samples:
            raise ValueError(f"num_variants must lie in [1, num_samples={self.num_samples}], "
                             f"got {self.num_variants}")
        if self.seed < 0:
            raise ValueError(f"seed must be a non-negative int (NumPy's seed range), got "
                             f"{self.seed}")
        if not (np.isfinite(self.state_bound) and self.state_bound > 0):
            raise ValueError(f"state_bound must be finite and > 0, got {self.state_bound}")
        special = int(self.mean_sample) + int(self.brake_sample)
        if special >= self.num_samples and special > 0:
            raise ValueError(f"num_samples={self.num_samples} leaves no noisy sample beside the "
                             f"{special} special samples; raise num_samples")

    def sigma_vector(self, nu: int) -> np.ndarray:
        """(nu,) per-dimension sigma."""
        sigma = np.atleast_1d(np.asarray(self.sigma, dtype=float))
        if sigma.shape == (1,):
            return np.full(nu, sigma[0])
        if sigma.shape != (nu,):
            raise ValueError(f"sigma has {sigma.shape[0]} entries but the model has nu={nu} "
                             "controls; give one value or one per control")
        return sigma
