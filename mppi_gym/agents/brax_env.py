"""A registered task as a Brax environment on its MJX copy, for Brax PPO (:mod:`.brax_ppo`).

:class:`TaskBraxEnv` turns a registered task into a Brax environment: the world's model on MJX
and the observation ``[qpos, qvel, goal, scene]`` of the Gymnasium env. Its reward is one of the
Gymnasium env's (``gym.make(id, reward=...)``), computed in JAX from the MJX data:

    cost     ``-cost`` from the same :meth:`Task.cost_terms` that MPPI minimises (the default);
    shaped   the task's shaped reward for RL (:mod:`mppi_gym.tasks.rewards`: potential-based
             progress toward the goal, success bonus, contact, effort and time penalties) with
             the task's weights or ``reward_weights``, by the one definition in JAX
             (:func:`~mppi_gym.tasks.rewards.goal_reward_terms`) on the task's goal test
             (:meth:`Task.goal_test`: the tracked point, e.g. the robot's xy or the hand
             site's ``data.site_xpos``, the radius and the obstacles' ``contact`` sensors).

With ``features=NAME`` the policy sees the task's feature map (:meth:`Task.rl_features`, goal
and obstacles relative to the robot or the hand, nearest first) instead of the raw
observation: the one ``jax.numpy`` map, on arrays gathered from the MJX data, so the same
numbers as SB3's ``feature_map(obs)`` on the Gymnasium observation of the same state, and a
policy trained here acts on it in the Gymnasium world. Where the goal test names the robot's
collision geoms (``clearance_geoms``), the shaped reward takes its clearance weight here too:
their gaps to the sphere obstacles from the MJX geom placements (capsules and boxes,
:class:`~mppi_gym.tasks.features.ArmGaps`), as ``mj_geomDistance`` gives them to the NumPy
side.

A task's scene (obstacle layout) changes model fields, which the Gymnasium env samples in NumPy
at every reset; here a bank of ``layouts`` episode starts is drawn once with the Gymnasium env's
own sampler (seeds ``layout_seed + i``, far from the evaluation seeds 0, 1, ...), and every Brax
reset picks one, with that layout's model fields written into the MJX model of that episode.

Episodes: for the tasks with a goal test in JAX (:meth:`Task.goal_test`; under either reward) the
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

The policy's actions in [-1, 1] are mapped onto the Gymnasium action box by :func:`to_ctrl`,
which the trained policy (:mod:`.brax_policy`) applies too.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.agents.sb3_features import FeatureMap, feature_map
from mppi_gym.engines.base import Trajectory
from mppi_gym.engines.mjx_import import mjx  # first, as brax imports MJX: prints to stderr
from mppi_gym.tasks.features import ArmGaps
from mppi_gym.tasks.rewards import GOAL_REWARD_TERMS, control_effort, goal_reward_terms

try:
    from brax.envs import base as envs_base
except ImportError as _err:
    raise type(_err)(
        f"Brax PPO needs brax, which is not installed ({_err.name} is missing): "
        "pip install 'mppi_gym[brax]'", name=_err.name) from _err

__all__ = ["REWARDS", "TaskBraxEnv", "to_ctrl"]

REWARDS = ("cost", "shaped")


def to_ctrl(action: jax.Array, low: jax.Array, high: jax.Array) -> jax.Array:
    """Brax's actions in [-1, 1] -> the Gymnasium env's action box [low, high]."""
    return low + (jnp.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (high - low)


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
            of the task's :attr:`~mppi_gym.tasks.Task.feature_maps` with an MJX version.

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
        self._goal = task.goal_test(world.model)
        if reward == "shaped" and self._goal is None:
            raise ValueError(f"{env_id}: the shaped reward of {type(task).__name__} has no JAX "
                             f"version in TaskBraxEnv ({type(task).__name__}.goal_test gives "
                             "None); use reward='cost'")
        # The clearance term: the robot's gap to the nearest obstacle (the task's geoms).
        self._clearance: ArmGaps | None = None
        if getattr(self.reward_weights, "clearance", 0.0):
            assert self._goal is not None  # the shaped reward, checked above
            if self._goal.clearance_geoms is None:
                raise ValueError(f"{env_id}: the shaped reward's clearance term (weight "
                                 f"{self.reward_weights.clearance}) has no JAX version in "
                                 f"TaskBraxEnv for {type(task).__name__} (its goal_test "
                                 "gives no clearance_geoms); set clearance=0 (SB3 trains "
                                 "with it)")
            self._clearance = ArmGaps(world.model, list(self._goal.clearance_geoms),
                                      far=self.reward_weights.clearance_margin)
        self.features = features
        self.feature_map: FeatureMap | None = None
        self._needs_kinematics = False
        if features is not None:
            self.feature_map = feature_map(features, task)  # ValueError: unknown or not this task's
            spec = self.feature_map.features
            if spec.mjx_inputs is None:
                with_jax = [name for name in task.feature_maps
                            if task.rl_features(name).mjx_inputs is not None]
                raise ValueError(f"{env_id}: feature map {features!r} has no JAX version in "
                                 f"TaskBraxEnv (those of {type(task).__name__} with one: "
                                 f"{', '.join(with_jax) or 'none'}); use features=None (SB3 "
                                 "trains with it)")
            self._needs_kinematics = spec.kinematics
            self._mjx_inputs, self._compute = spec.mjx_inputs, spec.compute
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
        kin = mjx.kinematics(self._model, data) if self._needs_kinematics else None
        return self._compute(obs, self._mjx_inputs(kin, obs))

    def _goal_metrics(self) -> dict[str, jax.Array]:
        zero = jnp.zeros(())
        names = ["success", "goal_reached", "contact"]
        if self.reward == "shaped":
            names += [f"reward_{k}" for k in GOAL_REWARD_TERMS]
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
        ctrl = to_ctrl(action, self.action_low, self.action_high)
        before = state.pipeline_state
        data = jax.lax.fori_loop(0, self.substeps, lambda _, d: mjx.step(model, d),
                                 before.replace(ctrl=ctrl))
        # Sensors and positions at the state the action produced, as the world reads them.
        data = mjx.forward(model, data)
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
        touching = jnp.any(data.sensordata[test.contact_sensors] > 0).astype(jnp.float32)
        reached = (distance < test.radius).astype(jnp.float32)
        touched = jnp.maximum(touched_before, touching)
        success = reached * (1.0 - touched)  # the goal without ever touching an obstacle
        terms: dict[str, jax.Array] = {}
        reward = -cost
        if self.reward == "shaped":
            clearance: Any = jnp.inf
            if self._clearance is not None:
                # The geoms at the state the step reached (as the world reads them).
                obstacles = tail[self.task.goal_dim:].reshape(-1, 4)
                gaps, _ = self._clearance(data, obstacles[:, :3], obstacles[:, 3])
                clearance = jnp.min(gaps)
            terms = goal_reward_terms(distance_before, distance, terminated=reached > 0,
                                      success=success > 0, contact=touching > 0,
                                      effort=control_effort(ctrl, self._ctrl_scale),
                                      weights=self.reward_weights, clearance=clearance)
            reward = sum(terms.values(), jnp.zeros(()))
        live = 1.0 - ended_before  # past the end (no reset): absorbing, reward 0
        metrics.update({"cost": cost * live, "success": success * live,
                        "goal_reached": reached * live, "contact": touching * live},
                       **{f"reward_{k}": v * live for k, v in terms.items()})
        done = jnp.maximum(reached, ended_before)
        info = {**state.info, "touched": touched, "ended": done}
        return state.replace(pipeline_state=data, obs=obs, reward=reward * live, done=done,
                             metrics=metrics, info=info)
