"""Brax PPO on the task's MJX copy, used like :class:`~mppi_gym.agents.MPPIAgent`.

:class:`TaskBraxEnv` turns a registered task into a Brax environment: the world's model on MJX,
``reward = -cost`` from the same :meth:`Task.cost_terms` that MPPI minimises and that the
Gymnasium env reports, and the observation ``[qpos, qvel, goal, scene]`` of the Gymnasium env.
A task's scene (obstacle layout) changes model fields, which the Gymnasium env samples in NumPy
at every reset; here a bank of ``layouts`` episode starts is drawn once with the Gymnasium env's
own sampler (seeds ``layout_seed + i``, far from the evaluation seeds 0, 1, ...), and every Brax
reset picks one, with that layout's model fields written into the MJX model of that episode.

:func:`train_ppo` runs ``brax.training.agents.ppo.train`` on it and returns a
:class:`BraxPolicy`, whose ``act(obs)`` runs in the ordinary evaluation loop on the Gymnasium env
(:func:`mppi_gym.evaluation.run_episodes`), on the same ids and seeds as MPPI. Brax comes with
the ``brax`` extra and is imported only here.

Episodes end at the Gymnasium env's time limit; early termination on success is not modelled
(the cost near the goal is what the policy then keeps minimising).

:func:`save_policy` writes a trained policy as an ``.npz`` (its parameters and a JSON header
with the network shape, the id and the action box; no pickle) and :func:`load_policy` reads it
back (``mppi-gym eval ID --agent brax:PATH``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import json
import os
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mppi_gym.engines.base import Trajectory

try:
    from brax.envs import base as envs_base
except ImportError as _err:
    raise ImportError(
        f"Brax PPO needs brax, which is not installed ({_err.name} is missing): "
        "pip install 'mppi_gym[brax]'", name=_err.name) from _err

__all__ = ["BraxPolicy", "PPOConfig", "PolicyCheckpoint", "TaskBraxEnv", "initial_checkpoint",
           "load_policy", "policy_from_checkpoint", "save_policy", "train_ppo"]

CHECKPOINT_FORMAT = "mppi_gym.brax_ppo.policy/1"


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Brax PPO settings (``brax.training.agents.ppo.train`` arguments of the same names)."""

    num_timesteps: int = 2_000_000
    num_envs: int = 128
    unroll_length: int = 20
    batch_size: int = 128
    num_minibatches: int = 8
    num_updates_per_batch: int = 4
    learning_rate: float = 3e-4
    entropy_cost: float = 1e-3
    discounting: float = 0.97
    reward_scaling: float = 1.0
    normalize_observations: bool = True
    policy_hidden_layer_sizes: tuple[int, ...] = (64, 64)
    value_hidden_layer_sizes: tuple[int, ...] = (128, 128)
    num_evals: int = 2

    def __post_init__(self) -> None:
        for name in ("num_timesteps", "num_envs", "unroll_length", "batch_size",
                     "num_minibatches", "num_updates_per_batch", "num_evals"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"PPOConfig.{name} must be a positive int, got {value!r}")
        if (self.batch_size * self.num_minibatches) % self.num_envs:
            raise ValueError(
                f"batch_size x num_minibatches ({self.batch_size} x {self.num_minibatches}) "
                f"must be a multiple of num_envs ({self.num_envs}), as Brax PPO requires")


def _to_ctrl(action: jax.Array, low: jax.Array, high: jax.Array) -> jax.Array:
    """Brax's actions in [-1, 1] -> the Gymnasium env's action box [low, high]."""
    return low + (jnp.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (high - low)


class TaskBraxEnv(envs_base.Env):
    """A registered task as a single (unbatched) Brax environment on MJX.

    Args:
        env_id: a registered ``mppi_gym/...`` id.
        env_kwargs: ``gym.make`` keyword arguments (task options).
        layouts: episode starts (state, goal, scene) drawn up front with the env's sampler.
        layout_seed: the seed of the first of them.
    """

    def __init__(self, env_id: str, env_kwargs: Mapping[str, Any] | None = None,
                 layouts: int = 256, layout_seed: int = 1_000_000) -> None:
        if not isinstance(layouts, int) or layouts < 1:
            raise ValueError(f"layouts must be a positive int, got {layouts!r}")
        world: Any = gym.make(env_id, **dict(env_kwargs or {})).unwrapped
        self.env_id = env_id
        self.task = task = world.task
        self.substeps = task.substeps
        space = world.action_space
        # The Gymnasium action box, which the policy's [-1, 1] actions are mapped onto.
        self.action_low, self.action_high = jnp.asarray(space.low), jnp.asarray(space.high)
        starts, edits = [], []
        for i in range(layouts):
            obs, _ = world.reset(seed=layout_seed + i)
            starts.append(obs)
            edits.append(task.scene_edits(world.model, task.split_obs(obs).scene))
        self._starts = jnp.asarray(np.stack(starts), dtype=jnp.float32)  # (L, obs_dim)
        self._model = mjx.put_model(world.model)
        self._edits = self._stack_edits(edits)
        world.close()

    def _stack_edits(self, edits: list[Any]) -> dict[str, tuple[np.ndarray, jax.Array]]:
        """field -> (indices, values (L, n, ...)); every layout must edit the same entries."""
        out: dict[str, tuple[np.ndarray, jax.Array]] = {}
        for field, (index, _) in edits[0].items():
            if not hasattr(self._model, field):
                raise ValueError(f"{self.env_id}'s scene edits {field!r}, which mjx.Model lacks")
            for e in edits:
                if field not in e or not np.array_equal(e[field][0], index):
                    raise ValueError(f"{self.env_id}'s layouts edit different entries of "
                                     f"{field!r}; a bank of layouts needs the same ones")
            out[field] = (np.asarray(index), jnp.asarray(np.stack([e[field][1] for e in edits])))
        return out

    @property
    def scene_fields(self) -> list[str]:
        """The MJX model fields each layout sets (those the task's scene edits)."""
        return list(self._edits)

    # -- the Brax interface -------------------------------------------------------------------

    @property
    def observation_size(self) -> int:
        return int(self.task.obs_dim)

    @property
    def action_size(self) -> int:
        return int(self.task.nu)

    @property
    def backend(self) -> str:
        return "mjx"

    def model_for(self, layout: jax.Array) -> Any:
        """The MJX model with layout ``layout``'s scene fields."""
        fields = {}
        for field, (index, values) in self._edits.items():
            fields[field] = getattr(self._model, field).at[index].set(values[layout])
        return self._model.replace(**fields)

    def reset(self, rng: jax.Array) -> Any:
        layout = jax.random.randint(rng, (), 0, self._starts.shape[0])
        start = self._starts[layout]
        nq, nv = self.task.nq, self.task.nv
        data = mjx.make_data(self._model).replace(qpos=start[:nq], qvel=start[nq:nq + nv])
        zero = jnp.zeros(())
        return envs_base.State(pipeline_state=data, obs=start, reward=zero, done=zero,
                               metrics={"cost": zero}, info={"layout": layout})

    def step(self, state: Any, action: jax.Array) -> Any:
        model = self.model_for(state.info["layout"])
        ctrl = _to_ctrl(action, self.action_low, self.action_high)
        data = state.pipeline_state.replace(ctrl=ctrl)
        data = jax.lax.fori_loop(0, self.substeps, lambda _, d: mjx.step(model, d), data)
        tail = state.obs[self.task.nq + self.task.nv:]  # goal and scene: fixed in an episode
        goal = tail[: self.task.goal_dim]
        traj = Trajectory(qpos=data.qpos[None, None], qvel=data.qvel[None, None],
                          sensordata=data.sensordata[None, None], layout=self.task.layout)
        cost = self.task.total_cost(traj, ctrl[None, None], goal)[0, 0]
        obs = jnp.concatenate([data.qpos, data.qvel, tail])
        # Brax's wrappers add their own metrics to the state's; keep theirs, update ours.
        return state.replace(pipeline_state=data, obs=obs, reward=-cost,
                             metrics={**state.metrics, "cost": cost})


class BraxPolicy:
    """A trained Brax policy used like :class:`~mppi_gym.agents.MPPIAgent`.

    Args:
        inference: ``make_policy(params, deterministic)`` of Brax PPO's networks, applied.
        obs_dim: the observation size it was trained on.
        low, high: the env's action box (the policy acts in [-1, 1]).
        checkpoint: its parameters and network shape, for :func:`save_policy`.
    """

    def __init__(self, inference: Callable[[jax.Array, jax.Array], Any], obs_dim: int,
                 low: np.ndarray, high: np.ndarray,
                 checkpoint: PolicyCheckpoint | None = None) -> None:
        self._obs_dim = obs_dim
        self.checkpoint = checkpoint  # what save_policy writes; None: not savable
        low_j, high_j = jnp.asarray(low), jnp.asarray(high)
        # A deterministic policy (the distribution's mode) ignores the sampling key it takes.
        key = jax.random.PRNGKey(0)
        self._act = jax.jit(lambda obs: _to_ctrl(inference(obs, key)[0], low_j, high_j))

    def reset(self, seed: int | None = None) -> None:
        """Feed-forward policies keep no state between steps; nothing to forget."""

    def act(self, obs: Any) -> np.ndarray:
        """(nu,) action for one observation (obs_dim,)."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != (self._obs_dim,):
            raise ValueError(f"observation has shape {obs.shape}, the policy was trained on "
                             f"({self._obs_dim},)")
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"observation holds NaN or inf at indices "
                             f"{np.flatnonzero(~np.isfinite(obs)).tolist()}")
        return np.asarray(self._act(jnp.asarray(obs)), dtype=np.float32)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3-style: (obs_dim,) -> ((nu,), None) or (n, obs_dim) -> ((n, nu), None)."""
        obs = np.asarray(observation)
        if obs.ndim == 1:
            return self.act(obs), None
        return np.stack([self.act(row) for row in obs]), None


def _device_put_replicated(tree: Any, devices: Any) -> Any:
    """``jax.device_put_replicated`` from public APIs: each leaf stacked once per device."""
    mesh = jax.sharding.Mesh(np.array(devices), ("devices",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("devices"))

    def put(leaf: Any) -> jax.Array:
        leaf = jnp.asarray(leaf)
        return jax.device_put(jnp.broadcast_to(leaf, (len(devices), *leaf.shape)), sharding)

    return jax.tree_util.tree_map(put, tree)


@contextlib.contextmanager
def _brax_jax_compat() -> Iterator[None]:
    """Brax 0.14.2 (the newest) calls ``jax.device_put_replicated``, which JAX 0.10 removed
    (google/brax#671). While Brax trains, and only where JAX lacks it, the function is given
    back, defined from public APIs as JAX defined it; afterwards it is taken away again."""
    try:
        jax.device_put_replicated  # noqa: B018 - probing: JAX raises AttributeError once removed
        missing = False
    except AttributeError:
        missing = True
    if missing:
        setattr(jax, "device_put_replicated", _device_put_replicated)  # noqa: B010
    try:
        yield
    finally:
        if missing:
            delattr(jax, "device_put_replicated")


def train_ppo(env: TaskBraxEnv, config: PPOConfig = PPOConfig(), seed: int = 0,
              progress: Callable[[int, Mapping[str, Any]], None] | None = None,
              ) -> tuple[BraxPolicy, dict[str, Any]]:
    """Brax PPO on ``env``; returns the deterministic policy and Brax's last metrics."""
    ppo = importlib.import_module("brax.training.agents.ppo.train")
    networks = importlib.import_module("brax.training.agents.ppo.networks")
    spec = gym.spec(env.env_id)
    if spec.max_episode_steps is None:
        raise ValueError(f"{env.env_id} has no time limit; Brax PPO needs an episode length")

    def network_factory(obs_size: Any, action_size: int, **kwargs: Any) -> Any:
        return networks.make_ppo_networks(
            obs_size, action_size, policy_hidden_layer_sizes=config.policy_hidden_layer_sizes,
            value_hidden_layer_sizes=config.value_hidden_layer_sizes, **kwargs)

    kwargs = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)
              if f.name not in ("policy_hidden_layer_sizes", "value_hidden_layer_sizes")}
    with _brax_jax_compat():
        _, params, metrics = ppo.train(  # the policy is rebuilt as load_policy builds it
            environment=env, episode_length=spec.max_episode_steps,
            network_factory=network_factory, seed=seed,
            progress_fn=progress or (lambda step, m: None), **kwargs)
    checkpoint = PolicyCheckpoint(
        env_id=env.env_id, obs_size=env.observation_size,
        action_low=np.asarray(env.action_low), action_high=np.asarray(env.action_high),
        policy_hidden_layer_sizes=tuple(config.policy_hidden_layer_sizes),
        normalize_observations=config.normalize_observations, params=(params[0], params[1]))
    policy = policy_from_checkpoint(checkpoint)
    return policy, {k: float(np.asarray(v)) for k, v in metrics.items()}


# --------------------------------------------------------------------------- checkpoints


@dataclasses.dataclass(frozen=True)
class PolicyCheckpoint:
    """What a Brax PPO policy needs to act again: the id it was trained on, its observation
    size, the env's action box (nu,) each, the policy network's layers (Brax's
    ``make_ppo_networks``: swish, tanh-normal actions), whether Brax's running statistics
    normalise its input, and ``params = (normalizer_params, policy_params)`` as Brax returns."""

    env_id: str
    obs_size: int
    action_low: np.ndarray
    action_high: np.ndarray
    policy_hidden_layer_sizes: tuple[int, ...]
    normalize_observations: bool
    params: Any


def _networks(obs_size: int, action_size: int, hidden: tuple[int, ...],
              normalize_observations: bool) -> Any:
    """Brax PPO's networks as :func:`train_ppo` builds them."""
    networks = importlib.import_module("brax.training.agents.ppo.networks")
    stats = importlib.import_module("brax.training.acme.running_statistics")
    normalize = stats.normalize if normalize_observations else (lambda x, y: x)
    return networks.make_ppo_networks((obs_size,), action_size,
                                      preprocess_observations_fn=normalize,
                                      policy_hidden_layer_sizes=hidden)


def policy_from_checkpoint(checkpoint: PolicyCheckpoint) -> BraxPolicy:
    """The deterministic policy (the distribution's mode) of ``checkpoint``."""
    networks = importlib.import_module("brax.training.agents.ppo.networks")
    net = _networks(checkpoint.obs_size, len(checkpoint.action_low),
                    checkpoint.policy_hidden_layer_sizes, checkpoint.normalize_observations)
    inference = networks.make_inference_fn(net)(checkpoint.params, deterministic=True)
    return BraxPolicy(inference, checkpoint.obs_size, checkpoint.action_low,
                      checkpoint.action_high, checkpoint=checkpoint)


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
                       normalize_observations: bool = True, seed: int = 0) -> PolicyCheckpoint:
    """An untrained policy's checkpoint (Brax's initialisation from ``seed``): what training
    starts from, and a policy to test the checkpoint plumbing with."""
    low, high, hidden = np.asarray(action_low), np.asarray(action_high), tuple(hidden)
    params = _template(obs_size, len(low), hidden, normalize_observations, seed)
    return PolicyCheckpoint(env_id, obs_size, low, high, hidden, normalize_observations, params)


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
            "normalize_observations": ckpt.normalize_observations}
    arrays: dict[str, Any] = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf
                              in enumerate(jax.tree_util.tree_leaves(ckpt.params))}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)


def load_policy(path: str | os.PathLike[str]) -> BraxPolicy:
    """The policy :func:`save_policy` wrote to ``path``; a ValueError names what is wrong."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            files = {name: archive[name] for name in archive.files}
    except (OSError, ValueError) as err:
        raise ValueError(f"{path} is not a Brax policy checkpoint (an .npz written by "
                         f"mppi_gym.agents.brax_ppo.save_policy): {err}") from None
    try:
        meta = json.loads(str(files.pop("meta")))
        if meta["format"] != CHECKPOINT_FORMAT:
            raise ValueError(f"format {meta['format']!r}, expected {CHECKPOINT_FORMAT!r}")
        hidden = tuple(int(n) for n in meta["policy_hidden_layer_sizes"])
        low, high = np.asarray(meta["action_low"]), np.asarray(meta["action_high"])
        obs_size, normalize = int(meta["obs_size"]), bool(meta["normalize_observations"])
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"{path} is not a Brax policy checkpoint of this package: "
                         f"{type(err).__name__}: {err}") from None
    leaves, treedef = jax.tree_util.tree_flatten(_template(obs_size, len(low), hidden, normalize))
    saved = [files.get(f"leaf_{i:04d}") for i in range(len(leaves))]
    if len(files) != len(leaves) or any(
            a is None or a.shape != np.shape(b) for a, b in zip(saved, leaves, strict=True)):
        raise ValueError(f"{path}: its parameters do not fit a policy network of layers "
                         f"{hidden} for observations ({obs_size},) and {len(low)} actions")
    params = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(a) for a in saved])
    return policy_from_checkpoint(PolicyCheckpoint(meta["env_id"], obs_size, low, high, hidden,
                                                   normalize, params))
