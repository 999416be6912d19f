"""Brax PPO on the task's MJX copy, used like :class:`~mppi_gym.agents.MPPIAgent`.

:class:`TaskBraxEnv` turns a registered task into a Brax environment: the world's model on MJX
and the observation ``[qpos, qvel, goal, scene]`` of the Gymnasium env. Its reward is one of the
Gymnasium env's (``gym.make(id, reward=...)``), computed in JAX from the MJX data:

    cost     ``-cost`` from the same :meth:`Task.cost_terms` that MPPI minimises (the default);
    shaped   the task's shaped reward for RL (:mod:`mppi_gym.tasks.rewards`: potential-based
             progress toward the goal, success bonus, contact, effort and time penalties) with
             the task's weights or ``reward_weights``, from the quantities the Gymnasium env's
             metrics read (PointNav: the robot's xy; PandaReach: the hand site's
             ``data.site_xpos``; contact: the obstacles' ``contact`` sensors).

With ``features=NAME`` the policy sees the feature map of
:mod:`mppi_gym.agents.sb3_features` (goal and obstacles relative to the robot or the hand,
nearest first) instead of the raw observation, computed in JAX: the same numbers as the NumPy
map on the Gymnasium observation of the same state, so a policy trained here acts on
``feature_map(obs)`` in the Gymnasium world.

A task's scene (obstacle layout) changes model fields, which the Gymnasium env samples in NumPy
at every reset; here a bank of ``layouts`` episode starts is drawn once with the Gymnasium env's
own sampler (seeds ``layout_seed + i``, far from the evaluation seeds 0, 1, ...), and every Brax
reset picks one, with that layout's model fields written into the MJX model of that episode.

Episodes: for the tasks with a goal test in JAX (PointNav, PandaReach, under either reward) the
step that reaches the goal (the task's own radius, contact or not, as the Gymnasium env's
``terminated``) returns ``done = 1``; Brax's training wrappers then reset the episode, and the
shaped reward's potential of that terminal state is 0, as in the Gymnasium env. Success (goal
reached without ever touching an obstacle) pays its bonus on that step only. A caller that
keeps stepping past ``done`` without a reset gets ``done = 1`` and reward 0 from then on (an
absorbing end). The episode's flags (contact so far, ended) live in ``state.info`` and are
cleared whenever the step starts from a fresh start state (``data.time == 0``), which covers
Brax's auto-reset (it restores only ``pipeline_state`` and ``obs``). The previous goal distance
of the potential is read from the previous ``pipeline_state``, so it too is right after an
auto-reset. Other tasks (cost only) run to the time limit. The evaluation in the Gymnasium
world is unchanged. ``state.metrics`` holds ``cost``, ``success``, ``goal_reached`` and
``contact`` (steps in contact) and, for the shaped reward, each term as ``reward_<name>``; Brax
sums them over the episode (``eval/episode_success`` is the success rate).

:func:`train_ppo` runs ``brax.training.agents.ppo.train`` on it and returns a
:class:`BraxPolicy`, whose ``act(obs)`` runs in the ordinary evaluation loop on the Gymnasium env
(:func:`mppi_gym.evaluation.run_episodes`), on the same ids and seeds as MPPI. Brax comes with
the ``brax`` extra and is imported only here.

:func:`save_policy` writes a trained policy as an ``.npz`` (its parameters and a JSON header
with the network shape, the id, the action box, the training reward and feature map; no
pickle) and :func:`load_policy` reads it back (``mppi-gym eval ID --agent brax:PATH``),
rebuilding the feature map for the world's task.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import json
import os
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mppi_gym.agents.sb3_features import FEATURE_MAPS, FeatureMap, feature_map
from mppi_gym.engines.base import Trajectory

try:
    from brax.envs import base as envs_base
except ImportError as _err:
    raise ImportError(
        f"Brax PPO needs brax, which is not installed ({_err.name} is missing): "
        "pip install 'mppi_gym[brax]'", name=_err.name) from _err

__all__ = ["REWARDS", "BraxPolicy", "PPOConfig", "PolicyCheckpoint", "TaskBraxEnv",
           "initial_checkpoint", "load_policy", "policy_from_checkpoint", "save_policy",
           "train_ppo"]

CHECKPOINT_FORMAT = "mppi_gym.brax_ppo.policy/2"
# /1: before the training reward and the feature map were recorded (raw observations).
_FORMATS = ("mppi_gym.brax_ppo.policy/1", CHECKPOINT_FORMAT)
REWARDS = ("cost", "shaped")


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


def _to_ctrl(action: jax.Array, low: jax.Array, high: jax.Array) -> jax.Array:
    """Brax's actions in [-1, 1] -> the Gymnasium env's action box [low, high]."""
    return low + (jnp.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (high - low)


# --------------------------------------------------------------------------- goal tasks in JAX


@dataclasses.dataclass(frozen=True)
class _GoalTest:
    """What a goal-reaching task's metrics (:class:`~mppi_gym.tasks.ObstacleCourseMetrics`)
    and shaped reward read, for MJX data: the tracked point, the success radius [m] and the
    ``sensordata`` addresses of the obstacles' ``contact`` sensors' first reading (found)."""

    position: Callable[[Any], jax.Array]
    radius: float
    found: np.ndarray


def _found(model: mujoco.MjModel, sensors: list[str]) -> np.ndarray:
    return np.array([int(model.sensor(name).adr[0]) for name in sensors])


def _goal_test(task: Any, model: mujoco.MjModel) -> _GoalTest | None:
    """The JAX goal test of ``task`` (as its ``episode_metrics`` and ``shaped_reward`` define
    it in NumPy), or None for a task without one here."""
    name = type(task).__name__
    if name == "PointNavTask":
        from mppi_gym.tasks import point_nav

        return _GoalTest(lambda d: d.qpos[:2], float(task.goal_radius),
                         _found(model, point_nav.CONTACT_SENSORS))
    if name == "PandaReachTask":
        from mppi_gym.tasks import panda_reach

        ee = model.site(panda_reach.EE_SITE).id
        return _GoalTest(lambda d: d.site_xpos[ee], float(task.goal_radius),
                         _found(model, panda_reach.CONTACT_SENSORS))
    return None


def _obstacle_features(centres: jax.Array, radii: jax.Array, point: jax.Array) -> jax.Array:
    """Per obstacle, nearest surface first: centre - point and the gap to the surface."""
    rel = centres - point
    gap = jnp.linalg.norm(rel, axis=1) - radii
    order = jnp.argsort(gap, stable=True)
    return jnp.column_stack([rel[order], gap[order]]).ravel()


def _split(task: Any, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    a = task.nq
    b, c = a + task.nv, a + task.nv + task.goal_dim
    return obs[:a], obs[a:b], obs[b:c], obs[c:]


def _point_nav_features(task: Any, obs: jax.Array, hand: jax.Array | None) -> jax.Array:
    qpos, qvel, goal, scene = _split(task, obs)
    robot = qpos[:2]
    to_goal = goal - robot
    obstacles = scene.reshape(-1, 3)
    return jnp.concatenate([to_goal, jnp.linalg.norm(to_goal)[None], qvel[:2],
                            _obstacle_features(obstacles[:, :2], obstacles[:, 2], robot)])


def _reach_features(task: Any, obs: jax.Array, hand: jax.Array | None) -> jax.Array:
    assert hand is not None
    qpos, qvel, goal, scene = _split(task, obs)
    to_goal = goal - hand
    obstacles = scene.reshape(-1, 4)
    return jnp.concatenate([qpos, qvel, to_goal, jnp.linalg.norm(to_goal)[None], hand,
                            _obstacle_features(obstacles[:, :3], obstacles[:, 3], hand)])


def _reach_hand_site() -> str:
    from mppi_gym.tasks.panda_reach import EE_SITE

    return EE_SITE


# The JAX twins of sb3_features.FEATURE_MAPS: name -> (features(task, obs, hand), the site
# whose position at the observation's qpos is the hand (None: no hand)).
_JAX_FEATURES: dict[str, tuple[Callable[[Any, jax.Array, jax.Array | None], jax.Array],
                               Callable[[], str] | None]] = {
    "point_nav": (_point_nav_features, None),
    "reach": (_reach_features, _reach_hand_site),
}


class TaskBraxEnv(envs_base.Env):
    """A registered task as a single (unbatched) Brax environment on MJX.

    Args:
        env_id: a registered ``mppi_gym/...`` id.
        env_kwargs: ``gym.make`` keyword arguments (task options; the reward is set here).
        layouts: episode starts (state, goal, scene) drawn up front with the env's sampler.
        layout_seed: the seed of the first of them.
        reward: ``"cost"`` (``-cost``, the planner's objective) or ``"shaped"`` (the task's
            shaped reward for RL, as ``gym.make(env_id, reward="shaped")`` pays it).
        reward_weights: the shaped reward's weights (the task's ``default_reward_weights``
            type, e.g. :class:`~mppi_gym.tasks.rewards.GoalRewardWeights`; set ``gamma`` to
            PPO's ``discounting``); None: the task's own, as the Gymnasium env uses them.
        features: the policy's input: None (the raw observation) or a name of
            :data:`~mppi_gym.agents.sb3_features.FEATURE_MAPS` for this task.

    See the module docstring for episode ends, success and the metrics.
    """

    def __init__(self, env_id: str, env_kwargs: Mapping[str, Any] | None = None,
                 layouts: int = 256, layout_seed: int = 1_000_000, *, reward: str = "cost",
                 reward_weights: Any = None, features: str | None = None) -> None:
        if not isinstance(layouts, int) or layouts < 1:
            raise ValueError(f"layouts must be a positive int, got {layouts!r}")
        if not isinstance(reward, str) or reward not in REWARDS:
            raise ValueError(f"reward must be one of {', '.join(map(repr, REWARDS))}, got "
                             f"{reward!r}")
        kwargs = dict(env_kwargs or {})
        for key in ("reward", "reward_weights"):
            if key in kwargs:
                raise ValueError(f"pass {key} to TaskBraxEnv itself, not in env_kwargs")
        world: Any = gym.make(env_id, **kwargs).unwrapped
        self.env_id = env_id
        self.task = task = world.task
        self.substeps = task.substeps
        self.reward = reward
        self.reward_weights = task.reward_weights(reward, reward_weights)  # None for "cost"
        self._goal = _goal_test(task, world.model)
        if reward == "shaped" and self._goal is None:
            raise ValueError(f"{env_id}: the shaped reward of {type(task).__name__} has no JAX "
                             "version in TaskBraxEnv; use reward='cost'")
        self.features = features
        self.feature_map: FeatureMap | None = None
        self._hand: int | None = None
        if features is not None:
            self.feature_map = feature_map(features, task)  # ValueError: unknown or not this task's
            self._features, hand_site = _JAX_FEATURES[features]
            if hand_site is not None:
                self._hand = world.model.site(hand_site()).id
        space = world.action_space
        # The Gymnasium action box, which the policy's [-1, 1] actions are mapped onto.
        self.action_low, self.action_high = jnp.asarray(space.low), jnp.asarray(space.high)
        # The shaped reward's effort is relative to each control's largest magnitude.
        scale = np.maximum(np.abs(task.ctrl_low), np.abs(task.ctrl_high))
        self._ctrl_scale = jnp.asarray(np.where(np.isfinite(scale) & (scale > 0), scale, 1.0))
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
        """The policy's input: the feature map's size, else the observation's."""
        return int(self.feature_map.dim if self.feature_map is not None else self.task.obs_dim)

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

    def features_of(self, data: Any, obs: jax.Array) -> jax.Array:
        """The policy's input for the observation ``obs`` (obs_dim,) of MJX ``data``: the
        feature map of ``obs`` (the hand at ``obs``'s qpos, by the model's kinematics), or
        ``obs`` itself without one."""
        if self.features is None:
            return obs
        hand = None
        if self._hand is not None:
            hand = mjx.kinematics(self._model, data).site_xpos[self._hand]
        return self._features(self.task, obs, hand)

    def _goal_metrics(self) -> dict[str, jax.Array]:
        zero = jnp.zeros(())
        names = ["success", "goal_reached", "contact"]
        if self.reward == "shaped":
            names += [f"reward_{k}" for k in ("progress", "success", "contact", "effort", "time")]
        return dict.fromkeys(names, zero)

    def reset(self, rng: jax.Array) -> Any:
        layout = jax.random.randint(rng, (), 0, self._starts.shape[0])
        start = self._starts[layout]
        nq, nv = self.task.nq, self.task.nv
        data = mjx.make_data(self._model).replace(qpos=start[:nq], qvel=start[nq:nq + nv])
        zero = jnp.zeros(())
        metrics: dict[str, jax.Array] = {"cost": zero}
        info: dict[str, Any] = {"layout": layout}
        if self._goal is not None:
            # The start's positions (sites: the hand), as the Gymnasium env's reset computes
            # them: the first step's potential starts from there.
            data = mjx.forward(self.model_for(layout), data)
            metrics.update(self._goal_metrics())
            info.update(touched=zero, ended=zero)
        return envs_base.State(pipeline_state=data, obs=self.features_of(data, start),
                               reward=zero, done=zero, metrics=metrics, info=info)

    def step(self, state: Any, action: jax.Array) -> Any:
        layout = state.info["layout"]
        model = self.model_for(layout)
        ctrl = _to_ctrl(action, self.action_low, self.action_high)
        before = state.pipeline_state
        data = jax.lax.fori_loop(0, self.substeps, lambda _, d: mjx.step(model, d),
                                 before.replace(ctrl=ctrl))
        nq, nv = self.task.nq, self.task.nv
        tail = self._starts[layout, nq + nv:]  # goal and scene: fixed in an episode
        goal = tail[: self.task.goal_dim]
        traj = Trajectory(qpos=data.qpos[None, None], qvel=data.qvel[None, None],
                          sensordata=data.sensordata[None, None], layout=self.task.layout)
        cost = self.task.total_cost(traj, ctrl[None, None], goal)[0, 0]
        obs = self.features_of(data, jnp.concatenate([data.qpos, data.qvel, tail]))
        # Brax's wrappers add their own metrics and info to the state's; keep theirs.
        metrics = {**state.metrics, "cost": cost}
        if self._goal is None:
            return state.replace(pipeline_state=data, obs=obs, reward=-cost, metrics=metrics)
        test = self._goal
        # A step from a start state (time 0: a reset, or Brax's auto-reset, which restores
        # pipeline_state and obs only) begins a new episode: its flags start cleared.
        fresh = before.time == 0
        touched_before = jnp.where(fresh, 0.0, state.info["touched"])
        ended_before = jnp.where(fresh, 0.0, state.info["ended"])
        distance_before = jnp.linalg.norm(test.position(before) - goal)
        distance = jnp.linalg.norm(test.position(data) - goal)
        touching = jnp.any(data.sensordata[test.found] > 0).astype(jnp.float32)
        reached = (distance < test.radius).astype(jnp.float32)
        touched = jnp.maximum(touched_before, touching)
        success = reached * (1.0 - touched)  # the goal without ever touching an obstacle
        terms: dict[str, jax.Array] = {}
        reward = -cost
        if self.reward == "shaped":
            w = self.reward_weights
            phi_before, phi_after = -distance_before, (reached - 1.0) * distance  # 0: terminal
            effort = jnp.mean((ctrl / self._ctrl_scale) ** 2)
            terms = {"progress": w.progress * (w.gamma * phi_after - phi_before),
                     "success": w.success * success, "contact": -w.contact * touching,
                     "effort": -w.effort * effort, "time": -w.time * jnp.ones(())}
            reward = sum(terms.values(), jnp.zeros(()))
        live = 1.0 - ended_before  # past the end (no reset): absorbing, reward 0
        metrics.update({"cost": cost * live, "success": success * live,
                        "goal_reached": reached * live, "contact": touching * live},
                       **{f"reward_{k}": v * live for k, v in terms.items()})
        done = jnp.maximum(reached, ended_before)
        info = {**state.info, "touched": touched, "ended": done}
        return state.replace(pipeline_state=data, obs=obs, reward=reward * live, done=done,
                             metrics=metrics, info=info)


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
        self._act = jax.jit(lambda obs: _to_ctrl(inference(obs, key)[0], low_j, high_j))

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


# Brax PPO's pmap axis (brax.training.agents.ppo.train._PMAP_AXIS_NAME).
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
              max_wall_s: float | None = None) -> tuple[BraxPolicy, dict[str, Any]]:
    """Brax PPO on ``env``; returns the deterministic policy and Brax's last metrics.

    ``progress(step, metrics)`` is called at every evaluation (``config.num_evals``, the first
    at step 0). With ``max_wall_s``, training ends at the first evaluation after step 0 that
    comes later than ``max_wall_s`` seconds after the start (compilation included), or after
    which one more stretch between evaluations as long as the last one (from the second on:
    the first holds the compilation) would end later; the policy is then the one evaluated
    there and the metrics say ``training/stopped_on_wall_budget = 1``.
    ``training/env_steps`` is the steps trained.
    """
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
                policy_params_fn=params_fn, **kwargs)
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
    out.update({"training/env_steps": float(steps),
                "training/stopped_on_wall_budget": float(stopped)})
    return policy, out


# --------------------------------------------------------------------------- checkpoints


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
