"""MPPI with a physics simulator as the dynamics model (the paper's Algorithm 1).

One control step::

    V = clip(U + E)                                   (K, T, nu), E drawn once
    traj = engine.rollout(state, V)                   (K, T, ...)
    S_k = sum_t gamma^t C(x_{t+1,k}, v_{t,k})         (K,)  x_{t+1}: the state v_t produced
    w_k = exp(-(S_k - min S) / beta) / eta            eta = sum of the unnormalised weights
    beta <- 0.9 beta if eta > eta_max; 1.2 beta if eta < eta_min
    U* = sum_k w_k V_k;  apply u*_0;  U <- [u*_1, ..., u*_{T-1}, u*_{T-1}]

The formulas are pure functions (:mod:`mppi_gym.agents.formulas`); :class:`MPPIAgent` holds the
warm start, the fixed noise and an engine with domain-randomized model variants.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.agents.formulas import (
    discounted_cost,
    effective_sample_size,
    importance_weights,
    perturb,
    rollout_diverged,
    time_shift,
    update_beta,
)
from mppi_gym.agents.jit import jit_update
from mppi_gym.agents.plan import PlanDiagnostics, WarmStart
from mppi_gym.agents.sampling import sample_noise
from mppi_gym.engines import Engine, State, Trajectory, engine_class, resolve_engine
from mppi_gym.engines.model_edits import apply_options
from mppi_gym.randomization import Randomization, make_variants
from mppi_gym.settings import ENGINE_SETTINGS, MPPIConfig
from mppi_gym.tasks.base import Task

__all__ = ["MPPIAgent", "MPPIConfig", "PlanDiagnostics", "WarmStart", "discounted_cost",
           "effective_sample_size", "importance_weights", "jit_update", "perturb",
           "planner_variants", "rollout_diverged", "time_shift", "update_beta"]


def planner_variants(task: Task, config: MPPIConfig, varies_meshes: bool = True
                     ) -> tuple[list[mujoco.MjModel], Randomization]:
    """The planner's ``config.num_variants`` model copies of ``task`` and the ranges they were
    drawn from: the task's planner spec, randomization (for an engine that can or cannot vary
    meshes), the MjOption fields and time step (``task.planner_substeps``) of its planner."""
    randomization = task.planner_randomization(varies_meshes)
    variants = make_variants(task.planner_spec(), randomization, config.num_variants,
                             config.seed)
    for variant in variants:
        apply_options(variant, task.planner.options)
        if task.planner_substeps != task.substeps:
            variant.opt.timestep = task.control_dt / task.planner_substeps
    return variants, randomization


class MPPIAgent:
    """MPPI on a batched, domain-randomized copy of a task's MuJoCo model.

    Args:
        task: the task (``mppi_gym.make_task(id)``, a world's ``env.unwrapped.task``, or one
            of your own); ``mppi_gym.make_agent(env_or_id)`` builds the agent from either.
        config: MPPI settings; default: the task's (``task.mppi``).
        engine: ``auto`` (warp on a CUDA GPU, else mujoco), ``mujoco``, ``mjx`` or ``warp``.
        settings: that engine's settings (``MujocoSettings``, ``MjxSettings``,
            ``WarpSettings``); default: the task's own for it (``task.planner``). To change one
            field, ``dataclasses.replace(task.planner.warp, device="cpu")``.
        pinned_host, xla_command_buffers: how the update after the rollout is compiled (see
            :func:`jit_update`); they change its speed, never its result.

    Use it as ``action = agent.act(obs)`` in an ordinary Gymnasium loop, or through the SB3-style
    ``predict``; call ``reset()`` at the start of every episode. ``stage_timer``, when set to a
    callable, is called with (stage, seconds) for each stage of ``act``: ``rollout``,
    ``update`` (the jitted update queued) and ``host`` (the action on the host).
    """

    def __init__(
        self,
        task: Task,
        config: MPPIConfig | None = None,
        engine: str = "auto",
        settings: Any = None,
        *,
        pinned_host: bool | None = None,
        xla_command_buffers: bool = True,
    ) -> None:
        if not isinstance(task, Task):
            raise TypeError(
                f"MPPIAgent takes a Task, got {task!r}; for a registered id use "
                "mppi_gym.make_agent(id) or MPPIAgent(mppi_gym.make_task(id))")
        if config is not None and not isinstance(config, MPPIConfig):
            raise TypeError(f"config must be an MPPIConfig, got {type(config).__name__}")
        self.task = task
        self.config = config if config is not None else task.mppi
        cfg = self.config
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
        self.variants, self.randomization = planner_variants(task, cfg,
                                                             engine_cls.varies_meshes)
        model = self.variants[0]
        self.engine: Engine = engine_cls(self.variants, cfg.num_samples, cfg.horizon,
                                         task.planner_substeps, settings)
        self.nu = model.nu
        limited = model.actuator_ctrllimited.astype(bool)
        self.low = jnp.asarray(np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf))
        self.high = jnp.asarray(np.where(limited, model.actuator_ctrlrange[:, 1], np.inf))
        self.sigma = cfg.sigma_vector(self.nu)
        self._brake_index = 1 if (cfg.mean_sample and cfg.brake_sample) else (
            0 if cfg.brake_sample else None)
        self._noise = self._draw_noise(cfg.seed)
        self._sample = jax.jit(perturb, static_argnames="brake_index")
        # The update runs where JAX keeps the noise and the warm start (its default device).
        (device,) = self._noise.devices()
        self._update = jit_update(self._update_fn, device, pinned=pinned_host,
                                  command_buffers=xla_command_buffers)
        self._plans: dict[int, WarmStart] = {}
        self.stage_timer: Callable[[str, float], None] | None = None
        self._scene: np.ndarray | None = None
        # The goal on the device, uploaded again only when the observation's goal changes.
        self._goal: tuple[np.ndarray, jax.Array] | None = None
        self.last: PlanDiagnostics | None = None
        self._warned_mujoco = False  # MuJoCo's warnings are shown once per agent
        self._closed = False

    # ------------------------------------------------------------------ setup

    def _draw_noise(self, seed: int) -> jax.Array:
        cfg = self.config
        noise = sample_noise(cfg.noise, cfg.num_samples, cfg.horizon, self.sigma,
                             knots=cfg.knots, seed=seed)
        if cfg.mean_sample:
            noise[0] = 0.0  # sample 0 is the warm start itself
        return jnp.asarray(noise)

    def _initial_warm_start(self) -> WarmStart:
        plan = jnp.zeros((self.config.horizon, self.nu))
        controls = self._sample(plan, self._noise, self.low, self.high,
                                brake_index=self._brake_index)
        return WarmStart(controls, jnp.asarray(self.config.beta, dtype=controls.dtype))

    def reset(self, seed: int | None = None) -> None:
        """Forget the warm start and beta (every batch slot); with a seed, redraw the noise."""
        self._plans.clear()
        if seed is not None:
            if (not isinstance(seed, int | np.integer) or isinstance(seed, bool | np.bool_)
                    or seed < 0):
                raise ValueError(f"seed must be a non-negative int (NumPy's seed range) or "
                                 f"None, got {seed!r}")
            self._noise = self._draw_noise(seed)

    # ------------------------------------------------------------------ planning

    def _update_fn(self, traj: Trajectory, controls: jax.Array, goal: jax.Array,
                   beta: jax.Array, noise: jax.Array) -> dict[str, jax.Array]:
        """The whole update after the rollout, as one jitted function (one device round trip).

        Returns the action u*_0, the next call's controls V' = clip(shift(U*) + E) and beta,
        and the diagnostics.
        """
        cfg = self.config
        costs = self.task.total_cost(traj, controls, goal)
        diverged = rollout_diverged(traj.qpos, traj.qvel, cfg.state_bound, traj.diverged)
        rolled = jnp.ones_like(diverged) if traj.rolled is None else traj.rolled
        diverged = diverged & rolled  # a sample left out holds the buffers' old states
        rollout_costs = jnp.where(diverged | ~rolled, jnp.inf,
                                  discounted_cost(costs, cfg.gamma))
        weights, eta = importance_weights(rollout_costs, beta)
        best = jnp.einsum("k,ktu->tu", weights, controls)
        finite = jnp.isfinite(rollout_costs)
        next_controls = perturb(time_shift(best), noise, self.low, self.high, self._brake_index)
        action = jnp.clip(best[0], self.low, self.high)
        plan = jnp.clip(best, self.low, self.high)  # (T, nu) U*; plan[0] == action
        scalars = jnp.stack([
            beta, eta, jnp.min(jnp.where(finite, rollout_costs, jnp.inf)),
            effective_sample_size(weights), jnp.sum(finite), jnp.sum(diverged), jnp.sum(rolled),
        ]).astype(action.dtype)
        return {
            # (nu + 7 + T nu,): action, beta, eta, min cost, ESS, numbers of finite, diverged
            # and rolled-out samples, then the plan U* row by row
            "host": jnp.concatenate([action, scalars, plan.ravel()]),
            "next_controls": next_controls,
            "next_beta": update_beta(beta, eta, cfg.eta_min, cfg.eta_max),
            "costs": rollout_costs,
            "weights": weights,
        }

    def _check_obs(self, obs: Any) -> np.ndarray:
        obs = _as_observation(obs)
        expected = (self.task.obs_dim,)
        if obs.shape != expected:
            raise ValueError(
                f"observation has shape {obs.shape}, expected {expected} for task "
                f"{type(self.task).__name__}; pass the env's observation unchanged "
                "(use predict() for a batch)"
            )
        if not np.all(np.isfinite(obs)):
            bad = np.flatnonzero(~np.isfinite(obs)).tolist()
            raise ValueError(f"observation holds NaN or inf at indices {bad}: the state estimate "
                             "is broken; reset the environment or fix the sensor pipeline")
        return obs

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("this MPPIAgent is closed (close() released its engine): "
                               "build a new agent to plan again")

    def _plan(self, obs: Any, slot: int) -> np.ndarray:
        start = time.perf_counter()
        obs = self._check_obs(obs)
        parts = self.task.split_obs(obs)
        if parts.scene.size and (self._scene is None or not np.array_equal(parts.scene,
                                                                           self._scene)):
            self.engine.set_fields(self.task.scene_edits(self.engine.model, parts.scene))
            self._scene = parts.scene.copy()
        current = self._plans.get(slot) or self._initial_warm_start()
        timer = self.stage_timer
        t = time.perf_counter()
        traj = self.engine.rollout(State(parts.qpos, parts.qvel), current.controls)
        # Engines on MuJoCo C hand over its warnings instead of printing K of them.
        mujoco_warnings: tuple[str, ...] = getattr(self.engine, "last_warnings", ())
        if timer is not None:
            t = _mark(timer, "rollout", t)
        if self._goal is None or not np.array_equal(parts.goal, self._goal[0]):
            self._goal = (parts.goal.copy(), jnp.asarray(parts.goal))
        out = self._update(traj, current.controls, self._goal[1], current.beta, self._noise)
        if timer is not None:
            t = _mark(timer, "update", t)
        # Only the action and the scalars cross to the host, packed into one transfer; V' and
        # beta stay on the device.
        host = np.asarray(jax.device_get(out["host"]), dtype=np.float64)
        if timer is not None:
            _mark(timer, "host", t)
        action = host[: self.nu]
        beta, eta, min_cost, ess, *counts = host[self.nu:self.nu + 7]
        plan = host[self.nu + 7:].reshape(self.config.horizon, self.nu)
        num_finite, num_diverged, num_rolled = map(int, counts)
        if num_finite == 0:
            if num_diverged == num_rolled:
                why = (f"every MPPI rollout diverged (NaN or |state| > state_bound="
                       f"{self.config.state_bound:g}, or MuJoCo reset an unstable simulation) "
                       f"from this state (max |qvel| {np.max(np.abs(parts.qvel)):.3g}); check "
                       "the observation, and the model's timestep and solver")
            else:
                why = ("every MPPI rollout has a NaN or infinite cost; check the cost terms "
                       "and the state for NaN")
            warnings.warn(f"{why}. Returning the brake action and resetting the plan.",
                          RuntimeWarning, stacklevel=3)
            action = np.clip(np.zeros(self.nu), self.low, self.high)
            plan = np.tile(action, (self.config.horizon, 1))
            self._plans.pop(slot, None)
        else:
            self._plans[slot] = WarmStart(out["next_controls"], out["next_beta"])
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
        """(nu,) action for one observation (obs_dim,)."""
        self._check_open()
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
        MPPI is deterministic given its seed, so ``deterministic`` changes nothing.
        """
        self._check_open()
        obs = _as_observation(observation)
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


def _as_observation(obs: Any) -> np.ndarray:
    """``obs`` as a float64 array; anything that is not real numbers is refused by name."""
    if isinstance(obs, np.ndarray) and np.iscomplexobj(obs):
        raise TypeError(f"observation must hold real numbers, got dtype {obs.dtype}")
    try:
        # Integers are numbers: an int observation plans exactly as the same floats.
        return np.asarray(obs, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as err:
        raise TypeError(f"observation must be an array of numbers (the env's observation), "
                        f"got {type(obs).__name__}: {err}") from None


def _mark(timer: Callable[[str, float], None], stage: str, since: float) -> float:
    """Report ``stage`` as having taken the time since ``since``; returns now."""
    now = time.perf_counter()
    timer(stage, now - since)
    return now
