"""Brax PPO on the task's MJX copy, used like :class:`~mppi_gym.agents.MPPIAgent`.

:func:`train_ppo` runs ``brax.training.agents.ppo.train`` on a :class:`TaskBraxEnv`
(:mod:`.brax_env`: the task on MJX, its ``-cost`` or shaped reward and feature maps in JAX) and
returns a :class:`BraxPolicy` (:mod:`.brax_policy`: ``act(obs)`` in the Gymnasium world, and
its ``.npz`` checkpoint). Brax comes with the ``brax`` extra and is imported only by these three
modules; this one also holds the one shim over Brax's private internals
(:func:`_brax_jax_compat`), behind a probe of what JAX provides. The names of the other two
modules are re-exported here, the package's Brax API in one import.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.agents.brax_env import REWARDS, TaskBraxEnv, to_ctrl
from mppi_gym.agents.brax_policy import (
    CHECKPOINT_FORMAT,
    BraxPolicy,
    PolicyCheckpoint,
    initial_checkpoint,
    load_policy,
    policy_from_checkpoint,
    save_policy,
)

__all__ = ["CHECKPOINT_FORMAT", "REWARDS", "BraxPolicy", "PPOConfig", "PolicyCheckpoint",
           "TaskBraxEnv", "check_devices", "device_record", "initial_checkpoint", "load_policy",
           "policy_from_checkpoint", "save_policy", "to_ctrl", "train_ppo", "training_devices"]


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Brax PPO settings (``brax.training.agents.ppo.train`` arguments of the same names;
    ``max_grad_norm`` None: no clipping)."""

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
    clipping_epsilon: float = 0.3
    gae_lambda: float = 0.95
    max_grad_norm: float | None = None
    normalize_observations: bool = True
    policy_hidden_layer_sizes: tuple[int, ...] = (64, 64)
    value_hidden_layer_sizes: tuple[int, ...] = (128, 128)
    num_evals: int = 2
    num_eval_envs: int = 128
    num_resets_per_eval: int = 0

    def __post_init__(self) -> None:
        for name in ("num_timesteps", "num_envs", "unroll_length", "batch_size",
                     "num_minibatches", "num_updates_per_batch", "num_evals", "num_eval_envs"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"PPOConfig.{name} must be a positive int, got {value!r}")
        if not isinstance(self.num_resets_per_eval, int) or self.num_resets_per_eval < 0:
            raise ValueError(f"PPOConfig.num_resets_per_eval must be an int >= 0, got "
                             f"{self.num_resets_per_eval!r}")
        if not 0.0 < self.discounting <= 1.0:
            raise ValueError(f"PPOConfig.discounting must be in (0, 1], got {self.discounting!r}")
        if (self.batch_size * self.num_minibatches) % self.num_envs:
            raise ValueError(
                f"batch_size x num_minibatches ({self.batch_size} x {self.num_minibatches}) "
                f"must be a multiple of num_envs ({self.num_envs}), as Brax PPO requires")


def training_devices(count: int | None = None) -> list[Any]:
    """The devices Brax PPO trains on: the first ``count`` of ``jax.local_devices()`` (every
    local GPU, or the CPU), all of them for None.

    Raises:
        ValueError: ``count`` not between 1 and the number of local devices.
    """
    local = jax.local_devices()
    if count is None:
        return list(local)
    if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= len(local):
        raise ValueError(f"devices must be an int from 1 to the {len(local)} local "
                         f"{jax.default_backend()} device(s), got {count!r}")
    return list(local[:count])


def check_devices(config: PPOConfig, count: int) -> None:
    """Refuse a config that does not split evenly over ``count`` devices.

    Brax PPO runs one copy per device (``pmap``): each gets ``num_envs / count`` envs and
    ``batch_size / count`` samples of every minibatch, and asserts only the first. Refusing,
    rather than rounding, keeps the settings a report records the ones that trained.

    Raises:
        ValueError: naming the setting, its value and the device count, with the nearest
            values that split.
    """
    for name in ("num_envs", "batch_size"):
        value = getattr(config, name)
        if value % count:
            low, high = value - value % count, value - value % count + count
            fits = f"{low} or {high}" if low else f"{high}"
            raise ValueError(
                f"{name} {value} does not split over {count} devices (Brax PPO gives each "
                f"device {name} / {count}): use a multiple of {count} ({fits}), or fewer "
                f"devices")


def device_record(devices: Any) -> dict[str, Any]:
    """What a training report says of the devices: their count, kinds and names."""
    return {"device_count": len(devices),
            "device_kinds": sorted({str(d.device_kind) for d in devices}),
            "devices": [str(d) for d in devices]}


_PMAP_AXIS = "i"


def _device_put_replicated(tree: Any, devices: Any) -> Any:
    """``jax.device_put_replicated`` from public APIs: each leaf stacked once per device, on a
    mesh whose axis is Brax's pmap axis, so the training state's array types (JAX 0.10 writes
    the mesh's axes into them) are those of Brax's pmapped epochs and the epoch compiles once."""
    mesh = jax.sharding.Mesh(np.array(devices), (_PMAP_AXIS,))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(_PMAP_AXIS))

    def put(leaf: Any) -> jax.Array:
        leaf = jnp.asarray(leaf)
        return jax.device_put(jnp.broadcast_to(leaf, (len(devices), *leaf.shape)), sharding)

    return jax.tree_util.tree_map(put, tree)


def _unpmap_plain(tree: Any) -> Any:
    """Brax's ``_unpmap`` (the first device's copy of each leaf) as plain arrays, without the
    pmap mesh in their types."""
    return jax.tree_util.tree_map(
        lambda x: jnp.asarray(np.asarray(x.addressable_shards[0].data).squeeze(0)), tree)


@contextlib.contextmanager
def _brax_jax_compat(ppo: Any) -> Iterator[None]:
    """Brax 0.14.2 (the newest) on JAX 0.10, while ``ppo.train`` (the module ``ppo``) runs;
    everything is put back afterwards.

    * Brax calls ``jax.device_put_replicated``, which JAX 0.10 removed (google/brax#671):
      where JAX lacks it, it is given back, defined from public APIs as JAX defined it.
    * Under JAX 0.10's pmap the parameters Brax's ``_unpmap`` hands to its evaluator carry the
      pmap mesh in their array types, and so does the evaluation state the jitted evaluation
      returns and takes back next time; the types change from one evaluation to the next and
      every evaluation compiled again (measured: about 50 s each for PointNav on a CPU, as
      long as the first). ``_unpmap`` is replaced by one that gives plain arrays (a copy
      through the host: the parameters are small), so the evaluation compiles once.
    """
    try:
        jax.device_put_replicated  # noqa: B018 - probing: JAX raises AttributeError once removed
        missing = False
    except AttributeError:
        missing = True
    if missing:
        setattr(jax, "device_put_replicated", _device_put_replicated)  # noqa: B010
    unpmap = getattr(ppo, "_unpmap", None)
    if unpmap is not None:
        ppo._unpmap = _unpmap_plain
    try:
        yield
    finally:
        if missing:
            delattr(jax, "device_put_replicated")
        if unpmap is not None:
            ppo._unpmap = unpmap


class _OutOfTime(Exception):
    """Raised from Brax's progress callback to end training on the wall-clock budget."""


def train_ppo(env: TaskBraxEnv, config: PPOConfig = PPOConfig(), seed: int = 0,
              progress: Callable[[int, Mapping[str, Any]], None] | None = None,
              max_wall_s: float | None = None,
              devices: int | None = None) -> tuple[BraxPolicy, dict[str, Any]]:
    """Brax PPO on ``env``; returns the deterministic policy and Brax's last metrics.

    Training runs on the first ``devices`` local devices (:func:`training_devices`; None:
    all of them, e.g. every GPU of the machine), Brax's own data parallelism (``pmap``);
    ``num_envs`` and ``batch_size`` must split over them (:func:`check_devices`, checked
    before anything compiles). ``training/devices`` in the metrics is their count.

    ``progress(step, metrics)`` is called at every evaluation (``config.num_evals``, the first
    at step 0). With ``max_wall_s``, training ends at the first evaluation after step 0 that
    comes later than ``max_wall_s`` seconds after the start (compilation included), or after
    which one more stretch between evaluations as long as the last one (from the second on:
    the first holds the compilation) would end later; the policy is then the one evaluated
    there and the metrics say ``training/stopped_on_wall_budget = 1``.
    ``training/env_steps`` is the steps trained.
    """
    used = training_devices(devices)
    check_devices(config, len(used))
    ppo = importlib.import_module("brax.training.agents.ppo.train")
    networks = importlib.import_module("brax.training.agents.ppo.networks")
    spec = gym.spec(env.env_id)
    if spec.max_episode_steps is None:
        raise ValueError(f"{env.env_id} has no time limit; Brax PPO needs an episode length")

    def network_factory(obs_size: Any, action_size: int, **kwargs: Any) -> Any:
        return networks.make_ppo_networks(
            obs_size, action_size, policy_hidden_layer_sizes=config.policy_hidden_layer_sizes,
            value_hidden_layer_sizes=config.value_hidden_layer_sizes, **kwargs)

    latest: dict[str, Any] = {}
    start = time.perf_counter()

    def params_fn(step: int, make_policy: Any, params: Any) -> None:
        latest.update(step=int(step), params=params)  # called before that step's progress

    evals: list[float] = []  # when each evaluation after step 0 ended

    def progress_fn(step: int, metrics: Mapping[str, Any]) -> None:
        latest["metrics"] = metrics
        if progress is not None:
            progress(step, metrics)
        if max_wall_s is None or step <= 0 or step >= config.num_timesteps:
            return
        now = time.perf_counter()
        evals.append(now)
        stretch = evals[-1] - evals[-2] if len(evals) >= 2 else 0.0
        if now - start + stretch > max_wall_s and latest.get("step") == step:
            raise _OutOfTime

    kwargs = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)
              if f.name not in ("policy_hidden_layer_sizes", "value_hidden_layer_sizes")}
    stopped = False
    with _brax_jax_compat(ppo):
        try:
            _, params, metrics = ppo.train(  # the policy is rebuilt as load_policy builds it
                environment=env, episode_length=spec.max_episode_steps,
                network_factory=network_factory, seed=seed, progress_fn=progress_fn,
                policy_params_fn=params_fn, max_devices_per_host=len(used), **kwargs)
            steps = int(latest["step"])  # Brax rounds num_timesteps up to whole epochs
        except _OutOfTime:
            stopped = True
            params, metrics, steps = latest["params"], latest["metrics"], latest["step"]
    checkpoint = PolicyCheckpoint(
        env_id=env.env_id, obs_size=int(env.task.obs_dim),
        action_low=np.asarray(env.action_low), action_high=np.asarray(env.action_high),
        policy_hidden_layer_sizes=tuple(config.policy_hidden_layer_sizes),
        normalize_observations=config.normalize_observations, params=(params[0], params[1]),
        reward=env.reward, features=env.features, input_size=env.observation_size)
    policy = policy_from_checkpoint(checkpoint, features=env.feature_map)
    out = {k: float(np.asarray(v)) for k, v in metrics.items()}
    out.update({"training/env_steps": float(steps), "training/devices": float(len(used)),
                "training/stopped_on_wall_budget": float(stopped)})
    return policy, out
