"""The planners' noise, now in :mod:`mppi_gym.planners.sampling`; kept here so that older
imports keep working."""

from mppi_gym.planners.sampling import gaussian, halton_normal, halton_splines, sample_noise

__all__ = ["gaussian", "halton_normal", "halton_splines", "sample_noise"]
