"""A sampling planner with a physics simulator as its dynamics model, less its update rule.

One control step (``iterations`` rounds of it; every round but the last resamples around the
new plan without the shift)::

    V = clip(U + s * E)                               (K, T, nu), E drawn once; s = noise_scale
    traj = engine.rollout(state, V)                   (K, T, ...)
    S_k = sum_t gamma^t C(x_{t+1,k}, v_{t,k})         (K,)  inf where rollout k diverged
    U*, rule state, w = update(S, V, rule state)      the planner's own rule, pure JAX
    apply u*_0;  U <- [u*_1, ..., u*_{T-1}, u*_{T-1}]

:class:`SamplingPlanner` owns all but ``update``: observation checks, scene edits, the engine
and its randomized model variants, the warm start and shift, the noise, ``predict``, the
diagnostics and the one device round trip per round. A planner is a subclass (see below).
"""

from __future__ import annotations

import functools
import time
import warnings
from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.engines import Engine, State, Trajectory, engine_class, resolve_engine
from mppi_gym.planners.batched import EpisodeBatch, engine_groups, episode_count
from mppi_gym.planners.formulas import (
    discounted_cost,
    effective_sample_size,
    perturb,
    rollout_diverged,
    time_shift,
)
from mppi_gym.planners.jit import jit_update
from mppi_gym.planners.plan import PlanDiagnostics, WarmStart
from mppi_gym.planners.sampling import sample_noise
from mppi_gym.planners.support import (
    as_observation,
    checked_observation,
    handed_to_jax,
    mark,
    no_finite_rollout,
)
from mppi_gym.settings import ENGINE_SETTINGS, MPPIConfig
from mppi_gym.tasks.base import Task

__all__ = ["PlanUpdate", "SamplingPlanner"]


class PlanUpdate(NamedTuple):
    """What an update rule returns (JAX arrays, traced inside the jitted update)."""

    plan: jax.Array  # (T, nu) the new nominal plan U*, before the clip and the shift
    state: Any  # the rule's state for the next round (a pytree of arrays)
    weights: jax.Array  # (K,) each sample's share of the plan; zero for an infinite cost
    beta: Any = float("nan")  # () MPPI's temperature, for the diagnostics
    eta: Any = float("nan")  # () MPPI's sum of unnormalised weights, for the diagnostics


class SamplingPlanner(EpisodeBatch):
    """A sampling planner on a batched, domain-randomized copy of a task's MuJoCo model.

    Args:
        task: the task (``mppi_gym.make_task(id)``, a world's ``env.unwrapped.task``, or one
            of your own); ``mppi_gym.make_agent(env_or_id)`` builds the agent from either.
        config: sampling settings (K, T, sigma, noise, variants, seed; MPPI's temperature);
            default: the task's (``task.mppi``).
        engine: ``auto`` (warp on a CUDA GPU, else mujoco), ``mujoco``, ``mjx`` or ``warp``.
        settings: that engine's settings (``MujocoSettings``, ``MjxSettings``,
            ``WarpSettings``); default: the task's own for it (``task.planner``). To change one
            field, ``dataclasses.replace(task.planner.warp, device="cpu")``.
        planner_settings: the update rule's settings, an instance of ``Settings``; default
            ``Settings()``.
        pinned_host, xla_command_buffers: how the update after the rollout is compiled (see
            :func:`jit_update`); they change its speed, never its result.
        episodes: E >= 1 independent episodes planned together in one engine call (see
            "Several episodes per call" below); default 1.

    Use it as ``action = agent.act(obs)`` in an ordinary Gymnasium loop, or through the SB3-style
    ``predict``; call ``reset()`` at the start of every episode. ``stage_timer``, when set to a
    callable, is called with (stage, seconds) for each stage of ``act``: ``rollout``,
    ``update`` (the jitted update queued) and ``host`` (the action on the host).

    A subclass sets ``name``, ``Settings`` and defines :meth:`init_state` and :meth:`update`;
    it may override :meth:`noise_scale` and ``iterations`` (rounds per control step).

    Several episodes per call (``episodes`` E > 1, engine mujoco): see
    :class:`~mppi_gym.planners.batched.EpisodeBatch` (``act_batch``, ``last_batch``).
    """

    name: ClassVar[str] = "sampling"
    Settings: ClassVar[type]

    def __init__(
        self,
        task: Task,
        config: MPPIConfig | None = None,
        engine: str = "auto",
        settings: Any = None,
        *,
        planner_settings: Any = None,
        pinned_host: bool | None = None,
        xla_command_buffers: bool = True,
        episodes: int = 1,
    ) -> None:
        kind = type(self).__name__
        self.episodes = episode_count(episodes)
        if not isinstance(task, Task):
            raise TypeError(
                f"{kind} takes a Task, got {task!r}; for a registered id use "
                f"mppi_gym.make_agent(id) or {kind}(mppi_gym.make_task(id))")
        if config is not None and not isinstance(config, MPPIConfig):
            raise TypeError(f"config must be an MPPIConfig, got {type(config).__name__}")
        if planner_settings is None:
            planner_settings = self.Settings()
        elif not isinstance(planner_settings, self.Settings):
            raise TypeError(f"{kind} takes planner_settings of type {self.Settings.__name__}, "
                            f"got {type(planner_settings).__name__}")
        self.planner_settings = planner_settings
        self.task = task
        self.config = config if config is not None else task.mppi
        cfg = self.config
        self._check_config(cfg)
        # Before the engine is built: a cost of the wrong shape fails here, by name.
        task.check_cost_terms(cfg.num_samples, cfg.horizon)
        self.engine_name = resolve_engine(engine)
        engine_cls = engine_class(self.engine_name)
        if settings is None:
            settings = task.planner.engine(self.engine_name)
        elif not isinstance(settings, ENGINE_SETTINGS[self.engine_name]):
            raise TypeError(f"engine {self.engine_name!r} takes "
                            f"{ENGINE_SETTINGS[self.engine_name].__name__}, got "
                            f"{type(settings).__name__}")
        groups = engine_groups(self.episodes, engine_cls, self.engine_name)
        model, self.variants, self.randomization = task.planner_models(
            cfg.num_variants, cfg.seed, engine_cls.varies_meshes)
        self.engine: Engine = engine_cls(self.variants, self.episodes * cfg.num_samples,
                                         cfg.horizon, task.planner_substeps, settings,
                                         **groups)
        self.nu = model.nu
        limited = model.actuator_ctrllimited.astype(bool)
        self.low = jnp.asarray(np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf))
        self.high = jnp.asarray(np.where(limited, model.actuator_ctrlrange[:, 1], np.inf))
        self.sigma = cfg.sigma_vector(self.nu)
        self._brake_index = self._brake_rows()
        self._noise = self._draw_noise(cfg.seed)
        self._sample = jax.jit(perturb, static_argnames="brake_index")
        # The update runs where JAX keeps the noise and the warm start (its default device).
        (self._device,) = self._noise.devices()
        self._pinned, self._command_buffers = pinned_host, xla_command_buffers
        self._updates: dict[tuple[Any, ...], Any] = {}
        self._plans: dict[int, WarmStart] = {}
        self.stage_timer: Callable[[str, float], None] | None = None
        self._scene: np.ndarray | None = None
        # The goal on the device, uploaded again only when the observation's goal changes.
        self._goal: tuple[np.ndarray, jax.Array] | None = None
        self.last: PlanDiagnostics | None = None
        self._warned_mujoco = False  # MuJoCo's warnings are shown once per agent
        self._closed = False
        self._init_batch()

    # ------------------------------------------------------------------ the rule

    iterations: int = 1  # rounds of rollout and update per control step

    def init_state(self, dtype: Any) -> Any:
        """The update rule's state at the start of an episode (a pytree of arrays)."""
        raise NotImplementedError

    def update(self, costs: jax.Array, controls: jax.Array, state: Any) -> PlanUpdate:
        """The update rule, pure JAX: rollout costs S (K,) (inf where a rollout diverged or
        was left out) and the sampled controls V (K, T, nu) -> :class:`PlanUpdate`."""
        raise NotImplementedError

    def noise_scale(self, state: Any, iteration: int) -> jax.Array | None:
        """Factor (broadcast to (K, T, nu)) on the drawn noise E for round ``iteration`` of a
        control step, from the rule's state; None leaves E as drawn."""
        return None

    def _check_config(self, config: MPPIConfig) -> None:
        """Refuse a config this planner cannot use (by default: any is fine)."""

    def _brake_rows(self) -> int | tuple[int, ...] | None:
        """The sample(s) that hold the all-zero sequence (after the mean sample, if any)."""
        cfg = self.config
        return (1 if cfg.mean_sample else 0) if cfg.brake_sample else None

    # ------------------------------------------------------------------ setup

    def _draw_noise(self, seed: int) -> jax.Array:
        cfg = self.config
        noise = sample_noise(cfg.noise, cfg.num_samples, cfg.horizon, self.sigma,
                             knots=cfg.knots, seed=seed)
        if cfg.mean_sample:
            noise[0] = 0.0  # sample 0 is the warm start itself
        return jnp.asarray(noise)

    def _perturb(self, plan: jax.Array, state: Any, iteration: int) -> jax.Array:
        """V = clip(plan + s E) (K, T, nu) for round ``iteration``."""
        scale = self.noise_scale(state, iteration)
        noise = self._noise if scale is None else self._noise * scale
        return perturb(plan, noise, self.low, self.high, self._brake_index)

    def _initial_warm_start(self) -> WarmStart:
        state = self.init_state(self._noise.dtype)
        plan = jnp.zeros((self.config.horizon, self.nu))
        if self.noise_scale(state, 0) is None:
            controls = self._sample(plan, self._noise, self.low, self.high,
                                    brake_index=self._brake_index)
        else:
            controls = self._perturb(plan, state, 0)
        return WarmStart(controls, state)

    # ------------------------------------------------------------------ planning

    def _update_fn(self, traj: Trajectory, controls: jax.Array, goal: jax.Array, state: Any,
                   noise: jax.Array, *, final: bool, next_iteration: int) -> dict[str, jax.Array]:
        """The whole update after the rollout, as one jitted function (one device round trip).

        Returns the action u*_0, the next round's controls V' = clip(shift(U*) + s E) (no
        shift unless ``final``) and rule state, and the diagnostics.
        """
        cfg = self.config
        costs = self.task.total_cost(traj, controls, goal)
        diverged = rollout_diverged(traj.qpos, traj.qvel, cfg.state_bound, traj.diverged)
        rolled = jnp.ones_like(diverged) if traj.rolled is None else traj.rolled
        diverged = diverged & rolled  # a sample left out holds the buffers' old states
        rollout_costs = jnp.where(diverged | ~rolled, jnp.inf,
                                  discounted_cost(costs, cfg.gamma))
        new = self.update(rollout_costs, controls, state)
        best, weights = new.plan, new.weights
        finite = jnp.isfinite(rollout_costs)
        scale = self.noise_scale(new.state, next_iteration)
        noise = noise if scale is None else noise * scale
        next_controls = perturb(time_shift(best) if final else best, noise, self.low,
                                self.high, self._brake_index)
        action = jnp.clip(best[0], self.low, self.high)
        plan = jnp.clip(best, self.low, self.high)  # (T, nu) U*; plan[0] == action
        scalars = jnp.stack([
            jnp.asarray(new.beta, action.dtype), jnp.asarray(new.eta, action.dtype),
            jnp.min(jnp.where(finite, rollout_costs, jnp.inf)),
            effective_sample_size(weights), jnp.sum(finite), jnp.sum(diverged), jnp.sum(rolled),
        ]).astype(action.dtype)
        return {
            # (nu + 7 + T nu,): action, beta, eta, min cost, ESS, numbers of finite, diverged
            # and rolled-out samples, then the plan U* row by row
            "host": jnp.concatenate([action, scalars, plan.ravel()]),
            "next_controls": next_controls,
            "next_state": new.state,
            "costs": rollout_costs,
            "weights": weights,
        }

    def _jitted(self, final: bool, next_iteration: int) -> Any:
        key = (final, next_iteration)
        if key not in self._updates:
            fn = functools.partial(self._update_fn, final=final, next_iteration=next_iteration)
            self._updates[key] = jit_update(fn, self._device, pinned=self._pinned,
                                            command_buffers=self._command_buffers)
        return self._updates[key]

    def _check_obs(self, obs: Any) -> np.ndarray:
        return checked_observation(obs, self.task.obs_dim, type(self.task).__name__)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"this {type(self).__name__} is closed (close() released its "
                               "engine): build a new agent to plan again")

    def _plan(self, obs: Any, slot: int) -> np.ndarray:
        start = time.perf_counter()
        obs = self._check_obs(obs)
        parts = self.task.split_obs(obs)
        if parts.scene.size and (self._scene is None or not np.array_equal(parts.scene,
                                                                           self._scene)):
            self.engine.set_fields(self.task.scene_edits(self.engine.model, parts.scene))
            self._scene = parts.scene.copy()
        current = self._plans.get(slot) or self._initial_warm_start()
        if self._goal is None or not np.array_equal(parts.goal, self._goal[0]):
            self._goal = (parts.goal.copy(), jnp.asarray(parts.goal))
        timer = self.stage_timer
        state = State(parts.qpos, parts.qvel)
        # Every round but the last samples again around its plan, unshifted, on the device;
        # only the last one's action and scalars cross to the host.
        for i in range(self.iterations - 1):
            traj = self.engine.rollout(state, current.controls)
            out = self._jitted(False, i + 1)(handed_to_jax(traj), current.controls,
                                             self._goal[1], current.state, self._noise)
            current = WarmStart(out["next_controls"], out["next_state"])
        t = time.perf_counter()
        traj = self.engine.rollout(state, current.controls)
        # Engines on MuJoCo C hand over its warnings instead of printing K of them.
        mujoco_warnings: tuple[str, ...] = getattr(self.engine, "last_warnings", ())
        if timer is not None:
            t = mark(timer, "rollout", t)
        out = self._jitted(True, 0)(handed_to_jax(traj), current.controls, self._goal[1],
                                    current.state, self._noise)
        if timer is not None:
            t = mark(timer, "update", t)
        # Only the action and the scalars cross to the host, packed into one transfer; V' and
        # the rule's state stay on the device.
        host = np.asarray(jax.device_get(out["host"]), dtype=np.float64)
        if timer is not None:
            mark(timer, "host", t)
        action = host[: self.nu]
        beta, eta, min_cost, ess, *counts = host[self.nu:self.nu + 7]
        plan = host[self.nu + 7:].reshape(self.config.horizon, self.nu)
        num_finite, num_diverged, num_rolled = map(int, counts)
        if num_finite == 0:
            why = no_finite_rollout(self.name, self.config.state_bound,
                                    num_diverged == num_rolled, parts.qvel)
            warnings.warn(f"{why}. Returning the brake action and resetting the plan.",
                          RuntimeWarning, stacklevel=3)
            action = np.clip(np.zeros(self.nu), self.low, self.high)
            plan = np.tile(action, (self.config.horizon, 1))
            self._plans.pop(slot, None)
        else:
            self._plans[slot] = WarmStart(out["next_controls"], out["next_state"])
        self.last = PlanDiagnostics(
            eta=float(eta), beta=float(beta), min_cost=float(min_cost), ess=float(ess),
            plan_time_s=time.perf_counter() - start, num_finite=num_finite,
            num_diverged=num_diverged, num_rolled=num_rolled,
            num_warnings=len(mujoco_warnings),
            costs=out["costs"], weights=out["weights"], controls=current.controls,
            rollouts=traj, plan=plan,
        )
        if mujoco_warnings and not self._warned_mujoco:
            self._warned_mujoco = True
            warnings.warn(
                f"MuJoCo warned {len(mujoco_warnings)} times in this plan's "
                f"{self.config.num_samples} rollouts (once per rollout and kind; the first: "
                f"{mujoco_warnings[0]!r}). Shown once for this agent: later plans count them "
                "in agent.last.num_warnings", RuntimeWarning, stacklevel=3)
        return np.asarray(action, dtype=np.float32)

    def act(self, obs: Any) -> np.ndarray:
        """(nu,) action for one observation (obs_dim,) (a planner of one episode)."""
        self._check_open()
        self._refuse_one_observation()
        return self._plan(obs, slot=0)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """SB3-style: (obs_dim,) -> ((nu,), None) or a batch (n, obs_dim) -> ((n, nu), None).

        Each row of a batch keeps its own warm start; ``episode_start[i]`` resets row i's.
        With ``episodes`` E > 1 the batch must have E rows (a vector env of E worlds), planned
        in one engine call (:meth:`act_batch`); with E = 1, one call per row. The planner is
        deterministic given its seed, so ``deterministic`` changes nothing.
        """
        self._check_open()
        obs = as_observation(observation)
        if self.episodes > 1:
            if obs.ndim != 2 or len(obs) != self.episodes:
                raise ValueError(
                    f"observation has shape {obs.shape}; this {type(self).__name__} plans "
                    f"episodes={self.episodes} in one call: pass ({self.episodes}, "
                    f"{self.task.obs_dim}), one row per world, or build it with episodes=1")
            return self.act_batch(obs, episode_start), None
        if obs.ndim == 1:
            if episode_start is not None and np.size(episode_start) != 1:
                raise ValueError(f"episode_start has {np.size(episode_start)} entries for one "
                                 "observation; pass one flag (or a batch of observations)")
            if episode_start is not None and np.any(episode_start):
                self._plans.pop(0, None)
            return self.act(obs), None
        if obs.ndim != 2:
            raise ValueError(f"observation must be (obs_dim,) or (n, obs_dim), got {obs.shape}")
        if len(obs) == 0:
            raise ValueError(f"observation batch {obs.shape} is empty: predict needs at least "
                             "one row (n >= 1)")
        starts = (np.zeros(len(obs), bool) if episode_start is None
                  else np.asarray(episode_start, dtype=bool))
        if starts.shape != (len(obs),):
            raise ValueError(f"episode_start has shape {starts.shape}, expected ({len(obs)},): "
                             "one flag per row of the observation batch")
        actions = []
        for i, row in enumerate(obs):
            if starts[i]:
                self._plans.pop(i, None)
            actions.append(self._plan(row, slot=i))
        return np.stack(actions), None

    def close(self) -> None:
        """Release the engine; ``act`` and ``predict`` raise afterwards. Closing twice is
        harmless."""
        if not self._closed:
            self._closed = True
            self.engine.close()

