"""The paper's MPPI formulas, now in :mod:`mppi_gym.planners.formulas` (the planners' layer);
kept here so that older imports keep working."""

from mppi_gym.planners.formulas import (
    discounted_cost,
    effective_sample_size,
    importance_weights,
    perturb,
    rollout_diverged,
    time_shift,
    update_beta,
)

__all__ = ["discounted_cost", "effective_sample_size", "importance_weights", "perturb",
           "rollout_diverged", "time_shift", "update_beta"]
