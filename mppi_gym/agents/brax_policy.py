"""A trained Brax PPO policy behind ``act(obs)``, and its checkpoint file.

:class:`BraxPolicy` runs in the ordinary evaluation loop on the Gymnasium env
(:func:`mppi_gym.evaluation.run_episodes`), on the same ids and seeds as MPPI, applying the
feature map it was trained on (:mod:`mppi_gym.agents.sb3_features`) to each observation.

:func:`save_policy` writes a trained policy as an ``.npz`` (its parameters and a JSON header
with the network shape, the id, the action box, the training reward and feature map; no
pickle) and :func:`load_policy` reads it back (``mppi-gym eval ID --agent brax:PATH``),
rebuilding the feature map for the world's task.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.agents.brax_env import to_ctrl
from mppi_gym.agents.sb3_features import FEATURE_MAPS, FeatureMap, feature_map

__all__ = ["CHECKPOINT_FORMAT", "BraxPolicy", "PolicyCheckpoint", "initial_checkpoint",
           "load_policy", "policy_from_checkpoint", "save_policy"]

CHECKPOINT_FORMAT = "mppi_gym.brax_ppo.policy/2"
# /1: before the training reward and the feature map were recorded (raw observations).
_FORMATS = ("mppi_gym.brax_ppo.policy/1", CHECKPOINT_FORMAT)


class BraxPolicy:
    """A trained Brax policy used like :class:`~mppi_gym.agents.MPPIAgent`.

    Args:
        inference: ``make_policy(params, deterministic)`` of Brax PPO's networks, applied.
        obs_dim: the observation size it takes (the world's).
        low, high: the env's action box (the policy acts in [-1, 1]).
        checkpoint: its parameters and network shape, for :func:`save_policy`.
        features: the feature map its network was trained on (applied to every observation
            before the network, as in training), or None for the raw observation.
    """

    def __init__(self, inference: Callable[[jax.Array, jax.Array], Any], obs_dim: int,
                 low: np.ndarray, high: np.ndarray,
                 checkpoint: PolicyCheckpoint | None = None,
                 features: FeatureMap | None = None) -> None:
        if features is not None and features.obs_dim != obs_dim:
            raise ValueError(f"feature map {features.name!r} takes observations "
                             f"({features.obs_dim},), the policy ({obs_dim},)")
        self._obs_dim = obs_dim
        self.features = features
        self.checkpoint = checkpoint  # what save_policy writes; None: not savable
        low_j, high_j = jnp.asarray(low), jnp.asarray(high)
        # A deterministic policy (the distribution's mode) ignores the sampling key it takes.
        key = jax.random.PRNGKey(0)
        self._act = jax.jit(lambda obs: to_ctrl(inference(obs, key)[0], low_j, high_j))

    def reset(self, seed: int | None = None) -> None:
        """Feed-forward policies keep no state between steps; nothing to forget."""

    def act(self, obs: Any) -> np.ndarray:
        """(nu,) action for one observation (obs_dim,)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (self._obs_dim,):
            raise ValueError(f"observation has shape {obs.shape}, the policy was trained on "
                             f"({self._obs_dim},)")
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"observation holds NaN or inf at indices "
                             f"{np.flatnonzero(~np.isfinite(obs)).tolist()}")
        x = self.features(obs) if self.features is not None else obs
        return np.asarray(self._act(jnp.asarray(x, dtype=jnp.float32)), dtype=np.float32)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3-style: (obs_dim,) -> ((nu,), None) or (n, obs_dim) -> ((n, nu), None)."""
        obs = np.asarray(observation)
        if obs.ndim == 1:
            return self.act(obs), None
        return np.stack([self.act(row) for row in obs]), None


@dataclasses.dataclass(frozen=True)
class PolicyCheckpoint:
    """What a Brax PPO policy needs to act again: the id it was trained on, its observation
    size (the world's), the env's action box (nu,) each, the policy network's layers (Brax's
    ``make_ppo_networks``: swish, tanh-normal actions), whether Brax's running statistics
    normalise its input, ``params = (normalizer_params, policy_params)`` as Brax returns, the
    reward it was trained on, its feature map (None: the raw observation) and the network's
    input size (the map's; None: ``obs_size``)."""

    env_id: str
    obs_size: int
    action_low: np.ndarray
    action_high: np.ndarray
    policy_hidden_layer_sizes: tuple[int, ...]
    normalize_observations: bool
    params: Any
    reward: str = "cost"
    features: str | None = None
    input_size: int | None = None

    @property
    def network_input(self) -> int:
        """The policy network's input size."""
        return int(self.input_size if self.input_size is not None else self.obs_size)


def _networks(obs_size: int, action_size: int, hidden: tuple[int, ...],
              normalize_observations: bool) -> Any:
    """Brax PPO's networks as :func:`train_ppo` builds them."""
    networks = importlib.import_module("brax.training.agents.ppo.networks")
    stats = importlib.import_module("brax.training.acme.running_statistics")
    normalize = stats.normalize if normalize_observations else (lambda x, y: x)
    return networks.make_ppo_networks((obs_size,), action_size,
                                      preprocess_observations_fn=normalize,
                                      policy_hidden_layer_sizes=hidden)


def _task_of(env_id: str) -> Any:
    """The task of a fresh world of ``env_id`` (its default options)."""
    world = gym.make(env_id)
    try:
        return world.unwrapped.task  # type: ignore[attr-defined]
    finally:
        world.close()


def _feature_map_for(checkpoint: PolicyCheckpoint, task: Any) -> FeatureMap | None:
    """``checkpoint``'s feature map for ``task`` (None: the id's own), checked against its
    sizes; None without one."""
    if checkpoint.features is None:
        return None
    fmap = feature_map(checkpoint.features, task if task is not None
                       else _task_of(checkpoint.env_id))
    if (fmap.obs_dim, fmap.dim) != (checkpoint.obs_size, checkpoint.network_input):
        raise ValueError(f"feature map {fmap.name!r} maps observations ({fmap.obs_dim},) to "
                         f"({fmap.dim},), the checkpoint's policy takes "
                         f"({checkpoint.obs_size},) through ({checkpoint.network_input},)")
    return fmap


def policy_from_checkpoint(checkpoint: PolicyCheckpoint, task: Any = None,
                           features: FeatureMap | None = None) -> BraxPolicy:
    """The deterministic policy (the distribution's mode) of ``checkpoint``, behind its
    feature map: ``features`` where given, else rebuilt for ``task`` (None: the task of the
    checkpoint's id)."""
    networks = importlib.import_module("brax.training.agents.ppo.networks")
    if features is None:
        features = _feature_map_for(checkpoint, task)
    net = _networks(checkpoint.network_input, len(checkpoint.action_low),
                    checkpoint.policy_hidden_layer_sizes, checkpoint.normalize_observations)
    inference = networks.make_inference_fn(net)(checkpoint.params, deterministic=True)
    return BraxPolicy(inference, checkpoint.obs_size, checkpoint.action_low,
                      checkpoint.action_high, checkpoint=checkpoint, features=features)


def _template(obs_size: int, action_size: int, hidden: tuple[int, ...],
              normalize_observations: bool, seed: int = 0) -> Any:
    """Freshly initialised ``(normalizer_params, policy_params)``: the tree a checkpoint fills."""
    stats = importlib.import_module("brax.training.acme.running_statistics")
    specs = importlib.import_module("brax.training.acme.specs")
    net = _networks(obs_size, action_size, hidden, normalize_observations)
    return (stats.init_state(specs.Array((obs_size,), jnp.dtype("float32"))),
            net.policy_network.init(jax.random.PRNGKey(seed)))


def initial_checkpoint(env_id: str, obs_size: int, action_low: np.ndarray,
                       action_high: np.ndarray, hidden: tuple[int, ...] = (64, 64),
                       normalize_observations: bool = True, seed: int = 0, *,
                       reward: str = "cost", features: str | None = None) -> PolicyCheckpoint:
    """An untrained policy's checkpoint (Brax's initialisation from ``seed``): what training
    starts from, and a policy to test the checkpoint plumbing with. With ``features`` its
    network takes that map's output (for the task of ``env_id``)."""
    low, high, hidden = np.asarray(action_low), np.asarray(action_high), tuple(hidden)
    input_size = (feature_map(features, _task_of(env_id)).dim if features is not None
                  else None)
    params = _template(input_size or obs_size, len(low), hidden, normalize_observations, seed)
    return PolicyCheckpoint(env_id, obs_size, low, high, hidden, normalize_observations, params,
                            reward, features, input_size)


def save_policy(policy: BraxPolicy, path: str | os.PathLike[str]) -> None:
    """Write ``policy`` (from :func:`train_ppo` or :func:`load_policy`) to ``path`` (.npz)."""
    ckpt = policy.checkpoint
    if ckpt is None:
        raise ValueError("this BraxPolicy carries no checkpoint (make it with train_ppo, "
                         "load_policy or policy_from_checkpoint)")
    meta = {"format": CHECKPOINT_FORMAT, "env_id": ckpt.env_id, "obs_size": ckpt.obs_size,
            "action_low": np.asarray(ckpt.action_low).tolist(),
            "action_high": np.asarray(ckpt.action_high).tolist(),
            "policy_hidden_layer_sizes": list(ckpt.policy_hidden_layer_sizes),
            "normalize_observations": ckpt.normalize_observations,
            "reward": ckpt.reward, "features": ckpt.features,
            "input_size": ckpt.network_input}
    arrays: dict[str, Any] = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf
                              in enumerate(jax.tree_util.tree_leaves(ckpt.params))}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)


def load_policy(path: str | os.PathLike[str], env: gym.Env | None = None) -> BraxPolicy:
    """The policy :func:`save_policy` wrote to ``path``; a ValueError names what is wrong.

    With ``env`` (the world it will act in) a checkpoint of another id is refused and its
    feature map is rebuilt for that world's task; without, for the task of its own id.
    """
    try:
        with np.load(path, allow_pickle=False) as archive:
            files = {name: archive[name] for name in archive.files}
    except (OSError, ValueError) as err:
        raise ValueError(f"{path} is not a Brax policy checkpoint (an .npz written by "
                         f"mppi_gym.agents.brax_ppo.save_policy): {err}") from None
    try:
        meta = json.loads(str(files.pop("meta")))
        if meta["format"] not in _FORMATS:
            raise ValueError(f"format {meta['format']!r}, expected {CHECKPOINT_FORMAT!r}")
        hidden = tuple(int(n) for n in meta["policy_hidden_layer_sizes"])
        low, high = np.asarray(meta["action_low"]), np.asarray(meta["action_high"])
        obs_size, normalize = int(meta["obs_size"]), bool(meta["normalize_observations"])
        reward, features = str(meta.get("reward", "cost")), meta.get("features")
        input_size = int(meta.get("input_size", obs_size))
        if features is not None and features not in FEATURE_MAPS:
            raise ValueError(f"unknown feature map {features!r}")
        if features is None and input_size != obs_size:
            raise ValueError(f"input_size {input_size} without a feature map, for "
                             f"observations ({obs_size},)")
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path} is not a Brax policy checkpoint of this package: "
                         f"{type(err).__name__}: {err}") from None
    task = None
    if env is not None:
        env_id = env.spec.id if env.spec is not None else None
        if env_id is not None and env_id != meta["env_id"]:
            raise ValueError(f"{path} was trained on {meta['env_id']}, not on {env_id}; "
                             f"evaluate it on {meta['env_id']}")
        task = getattr(env.unwrapped, "task", None)
    leaves, treedef = jax.tree_util.tree_flatten(
        _template(input_size, len(low), hidden, normalize))
    saved = [files.get(f"leaf_{i:04d}") for i in range(len(leaves))]
    if len(files) != len(leaves) or any(
            a is None or a.shape != np.shape(b) for a, b in zip(saved, leaves, strict=True)):
        raise ValueError(f"{path}: its parameters do not fit a policy network of layers "
                         f"{hidden} for inputs ({input_size},) and {len(low)} actions")
    params = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(a) for a in saved])
    checkpoint = PolicyCheckpoint(meta["env_id"], obs_size, low, high, hidden, normalize,
                                  params, reward, features,
                                  input_size if features is not None else None)
    return policy_from_checkpoint(checkpoint, task=task)
