"""Policy inputs for the SB3 baselines: a task's RL feature map applied to NumPy observations.

A feature map is the task's (:meth:`Task.rl_features`, written once in ``jax.numpy``; see
:mod:`mppi_gym.tasks.features` and each task module for what it holds): :class:`FeatureMap`
gathers the arrays the map reads from MuJoCo C for each observation, calls the jitted map in
float64 (:func:`~mppi_gym.tasks.features.in_float64`: the numbers of the NumPy maps it
replaces) and converts its result with ``np.asarray``. A checkpoint records its map's name
(:func:`feature_map` rebuilds it for a world's task), and
:class:`~mppi_gym.agents.baselines.SB3Policy` applies it before the ``VecNormalize``
statistics, exactly as in training.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import numpy as np

from mppi_gym.tasks.features import FEATURE_MAP_NAMES, RLFeatures, in_float64

__all__ = ["FEATURE_MAPS", "FeatureMap", "FeatureObservation", "feature_map"]

# The names of the package's feature maps (each task offers its own: Task.feature_maps).
FEATURE_MAPS = FEATURE_MAP_NAMES


class FeatureMap:
    """``obs (obs_dim,) or (n, obs_dim) -> features (dim,) or (n, dim)`` (float64) for one
    task, by its :class:`~mppi_gym.tasks.features.RLFeatures`.

    Args:
        features: the task's map.
        obs_dim: the observation size it takes.
    """

    def __init__(self, features: RLFeatures, obs_dim: int) -> None:
        self.features = features
        self.name, self.obs_dim, self.dim = features.name, obs_dim, features.dim
        self._one = jax.jit(features.compute)
        self._many = jax.jit(jax.vmap(features.compute))

    def __call__(self, obs: Any) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1:] != (self.obs_dim,) or obs.ndim not in (1, 2):
            raise ValueError(f"feature map {self.name!r} takes observations ({self.obs_dim},) "
                             f"or (n, {self.obs_dim}), got {obs.shape}")
        gather = self.features.inputs
        if obs.ndim == 1:
            return np.asarray(in_float64(self._one, obs, gather(obs)), dtype=np.float64)
        rows = [gather(o) for o in obs]
        arrays = {key: np.stack([row[key] for row in rows]) for key in (rows[0] if rows else {})}
        out = in_float64(self._many, obs, arrays)
        return np.asarray(out, dtype=np.float64).reshape(len(obs), self.dim)


def feature_map(name: str, task: Any) -> FeatureMap:
    """The feature map ``name`` of ``task`` (a :class:`~mppi_gym.tasks.Task`); a ValueError
    for an unknown name or a map that is not one of the task's (:attr:`Task.feature_maps`)."""
    if name not in FEATURE_MAPS:
        raise ValueError(f"unknown feature map {name!r}; maps: {', '.join(FEATURE_MAPS)}")
    own = type(task).feature_maps
    if name not in own:
        theirs = f"its maps: {', '.join(own)}" if own else "it has none"
        raise ValueError(f"feature map {name!r} is not one of {type(task).__name__}'s ({theirs})")
    features = task.rl_features(name)
    if features.name != name:
        raise ValueError(f"{type(task).__name__}.rl_features({name!r}) gave the map "
                         f"{features.name!r}")
    return FeatureMap(features, task.obs_dim)


class FeatureObservation(gym.ObservationWrapper):
    """A world whose observations are ``features(obs)`` (for training behind a map)."""

    def __init__(self, env: gym.Env, features: FeatureMap) -> None:
        super().__init__(env)
        self.features = features
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(features.dim,),
                                                dtype=np.float64)

    def observation(self, observation: Any) -> np.ndarray:
        return self.features(observation)
