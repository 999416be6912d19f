"""Reinforcement-learning baselines behind the agent interface (``act``, ``reset``, ``predict``).

A trained stable-baselines3 model runs through the same evaluation loop as MPPI
(:func:`mppi_gym.evaluation.run_episodes`), on the same ids and seeds, so the numbers compare.
stable-baselines3 and torch (and sb3-contrib, for TQC) come with the ``rl`` extra and are
imported only here and in :mod:`mppi_gym.agents.sb3_training`.

A checkpoint is SB3's model zip, which also records the id and the reward it was trained on
and the feature map its policy sees observations through, if any
(:func:`save_checkpoint`, :mod:`mppi_gym.agents.sb3_features`), and where the policy saw
normalised observations, SB3's
``VecNormalize`` statistics next to it (``NAME.vecnormalize.pkl`` beside ``NAME.zip``), which
:meth:`SB3Policy.load` applies, so the policy normalises observations exactly as in training.
Both files are pickles: load only checkpoints you trust.
"""

from __future__ import annotations

import importlib
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np

ALGORITHMS = ("PPO", "SAC", "TD3", "A2C", "TQC")
# Algorithms of sb3-contrib rather than stable-baselines3.
CONTRIB_ALGORITHMS = ("TQC",)
# The attribute (saved in the model zip's data) that says what a checkpoint was trained on.
METADATA_KEY = "mppi_gym"
STATS_SUFFIX = ".vecnormalize.pkl"


def _sb3() -> Any:
    try:
        return importlib.import_module("stable_baselines3")
    except ImportError as err:
        raise type(err)(
            "RL baselines need stable-baselines3 and torch: pip install torch==2.13.0 "
            "'mppi_gym[rl]' (the pinned torch is the CPU build)", name=err.name
        ) from err


def _contrib() -> Any:
    try:
        return importlib.import_module("sb3_contrib")
    except ImportError as err:
        raise type(err)("TQC needs sb3-contrib: pip install 'mppi_gym[rl]'",
                        name=err.name) from err


def algorithm(name: str) -> Any:
    """The stable-baselines3 (or sb3-contrib) class called ``name``: one of
    :data:`ALGORITHMS`."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {', '.join(ALGORITHMS)}")
    return getattr(_contrib() if name in CONTRIB_ALGORITHMS else _sb3(), name)


def stats_path(model_path: str | os.PathLike[str]) -> Path:
    """Where the observation statistics of the checkpoint ``model_path`` (``NAME`` or
    ``NAME.zip``) lie: ``NAME.vecnormalize.pkl`` in the same folder."""
    path = Path(model_path)
    stem = path.name[:-4] if path.name.endswith(".zip") else path.name
    return path.with_name(stem + STATS_SUFFIX)


def save_checkpoint(model: Any, path: str | os.PathLike[str], *, env_id: str, reward: str,
                    normalizer: Any = None, features: str | None = None) -> Path:
    """Save ``model`` to ``path`` (``.zip`` added where missing) with the id and reward it was
    trained on and the name of its feature map (None: the raw observation), and
    ``normalizer`` (a ``VecNormalize``, or None) beside it (:func:`stats_path`). Returns the
    zip's path."""
    zip_path = Path(path)
    if zip_path.suffix != ".zip":
        zip_path = zip_path.with_name(zip_path.name + ".zip")
    zip_path.parent.mkdir(parents=True, exist_ok=True)
    stats = stats_path(zip_path)
    setattr(model, METADATA_KEY, {"env_id": env_id, "reward": reward, "features": features,
                                  "vecnormalize": stats.name if normalizer is not None
                                  else None})
    model.save(zip_path)
    if normalizer is not None:
        normalizer.save(str(stats))
    elif stats.exists():
        stats.unlink()  # an earlier checkpoint's statistics must not be applied to this one
    return zip_path


def load_normalizer(path: str | os.PathLike[str], obs_shape: tuple[int, ...] | None = None
                    ) -> Any:
    """The ``VecNormalize`` saved at ``path`` (``VecNormalize.save``), without its vector env
    and frozen (``training=False``); a ValueError for a file that is not one, or whose
    statistics are for observations of another shape than ``obs_shape``."""
    vec_normalize = _sb3().common.vec_env.VecNormalize
    try:
        with open(path, "rb") as f:
            normalizer = pickle.load(f)  # SB3's own format: as trusted as the zip
    except Exception as err:  # pickle raises whatever the pickled classes raise
        raise ValueError(f"{path} holds no VecNormalize statistics ({type(err).__name__}: "
                         f"{err})") from None
    if not isinstance(normalizer, vec_normalize):
        raise ValueError(f"{path} holds a {type(normalizer).__name__}, not VecNormalize "
                         "statistics")
    shape = tuple(np.shape(normalizer.obs_rms.mean))
    if obs_shape is not None and normalizer.norm_obs and shape != tuple(obs_shape):
        raise ValueError(f"{path}: the statistics are for observations {shape}, the policy "
                         f"takes {tuple(obs_shape)}")
    normalizer.training = False
    return normalizer


class SB3Policy:
    """A stable-baselines3 model used like :class:`~mppi_gym.agents.MPPIAgent`.

    Args:
        model: a trained SB3 model (``model.predict`` as in SB3).
        deterministic: act with the policy's mean action (True) or sample it.
        normalizer: the ``VecNormalize`` the model was trained behind (its
            ``normalize_obs`` is applied to every observation first), or None.
        features: the feature map (:class:`~mppi_gym.agents.sb3_features.FeatureMap`) the
            model sees observations through, applied before ``normalizer``; None: none.
    """

    def __init__(self, model: Any, deterministic: bool = True, normalizer: Any = None,
                 features: Any = None) -> None:
        self.model = model
        self.deterministic = deterministic
        self.normalizer = normalizer
        self.features = features
        self._obs_shape = ((features.obs_dim,) if features is not None
                           else tuple(model.observation_space.shape))

    @classmethod
    def load(cls, path: str, algo: str = "PPO", deterministic: bool = True,
             stats: str | os.PathLike[str] | None = None, features: Any = None) -> SB3Policy:
        """Load a model saved with ``model.save(path)`` or :func:`save_checkpoint`, with the
        observation statistics at ``stats`` or, where None, those beside it
        (:func:`stats_path`) if there are any, and the feature map it was trained behind
        (``features``, built for the world's task: see
        :func:`~mppi_gym.evaluate.loading.load_agent`). A checkpoint that names statistics
        which are missing, or a feature map other than ``features``, is refused (a
        ValueError): the policy would see other inputs than in training."""
        model = algorithm(algo).load(path, device="cpu")
        meta = getattr(model, METADATA_KEY, None) or {}
        wanted = meta.get("features")
        given = getattr(features, "name", None)
        if wanted != given:
            raise ValueError(f"checkpoint {path} was trained on the feature map {wanted!r}, "
                             f"not {given!r}" + (" (mppi_gym.evaluate.loading.load_agent builds "
                                                 "it for a world)" if wanted else ""))
        recorded = meta.get("vecnormalize")
        if stats is None:
            beside = stats_path(path)
            if recorded and not beside.exists():
                raise ValueError(f"checkpoint {path} was trained on normalised observations, "
                                 f"but its statistics {beside} are missing")
            stats = beside if beside.exists() else None
        normalizer = (load_normalizer(stats, tuple(model.observation_space.shape))
                      if stats is not None else None)
        return cls(model, deterministic, normalizer, features)

    def reset(self, seed: int | None = None) -> None:
        """Feed-forward policies keep no state between steps; nothing to forget."""

    def _prepare(self, observation: Any) -> Any:
        if self.features is not None:
            observation = self.features(observation)
        if self.normalizer is None:
            return observation
        return self.normalizer.normalize_obs(np.asarray(observation, dtype=np.float64))

    def act(self, obs: Any) -> np.ndarray:
        """(nu,) action for one observation of the env's shape."""
        obs = np.asarray(obs)
        if obs.shape != self._obs_shape:
            raise ValueError(f"observation has shape {obs.shape}, the policy was trained on "
                             f"{self._obs_shape}")
        action, _ = self.model.predict(self._prepare(obs), deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float32)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3's own ``predict`` (batches included), observations normalised as in
        training."""
        return self.model.predict(self._prepare(observation), state=state,
                                  episode_start=episode_start, deterministic=deterministic)
