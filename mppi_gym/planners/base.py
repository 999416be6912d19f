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

import dataclasses
import functools
import time
import warnings
from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.engines import Engine, State, Trajectory, engine_class, resolve_engine
from mppi_gym.planners.formulas import (
    discounted_cost,
    effective_sample_size,
    perturb,
    rollout_diverged,
    time_shift,
)
from mppi_gym.planners.jit import jit_update
from mppi_gym.planners.plan import BatchDiagnostics, PlanDiagnostics, WarmStart
from mppi_gym.planners.sampling import sample_noise
from mppi_gym.planners.support import (
    as_observation,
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


class SamplingPlanner:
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

    Several episodes per call (``episodes`` E > 1, engines with ``supports_groups``: mujoco):
    the engine is built for E x K rollouts in E row groups, group e (rows e K .. e K + K - 1)
    rolling out of episode e's state on its own copies of the V variants, with episode e's
    scene edits. Each episode has its own noise (drawn as a lone planner with its seed would:
    the config's seed, or ``reset(seed, episode=e)``'s), warm start and rule state; the update
    after the rollout runs the single-episode update for every episode in one jitted call,
    one device round trip for all of them (:meth:`_batched_update_fn`). :meth:`act_batch`
    (and ``predict`` with E rows) plans all E observations (E, obs_dim) at once; episode e's
    actions equal, bit for bit, those of a planner with ``episodes=1`` run on episode e alone
    (the mujoco engine is deterministic). ``act`` is for E = 1 only; :attr:`last_batch` holds
    each episode's diagnostics (:attr:`last` is None after a batched plan).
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
        if (isinstance(episodes, bool) or not isinstance(episodes, int | np.integer)
                or episodes < 1):
            raise ValueError(f"episodes must be an int >= 1 (episodes planned in one engine "
                             f"call), got {episodes!r}")
        self.episodes = int(episodes)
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
        if self.episodes > 1 and not engine_cls.supports_groups:
            raise ValueError(f"episodes={self.episodes}: the {self.engine_name!r} engine plans "
                             "one episode per call; use engine='mujoco' to plan several "
                             "episodes in one call, or episodes=1")
        model, self.variants, self.randomization = task.planner_models(
            cfg.num_variants, cfg.seed, engine_cls.varies_meshes)
        # One group of K rows per episode (the keyword only where it is used: engines that
        # plan one episode per call need not take it).
        groups = {"groups": self.episodes} if self.episodes > 1 else {}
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
        self._updates: dict[tuple[bool, int], Any] = {}
        self._plans: dict[int, WarmStart] = {}
        self.stage_timer: Callable[[str, float], None] | None = None
        self._scene: np.ndarray | None = None
        # The goal on the device, uploaded again only when the observation's goal changes.
        self._goal: tuple[np.ndarray, jax.Array] | None = None
        self.last: PlanDiagnostics | None = None
        self._warned_mujoco = False  # MuJoCo's warnings are shown once per agent
        self._closed = False
        # The batched path (episodes > 1): every episode's noise (E, K, T, nu), warm starts
        # stacked (E, ...), which episodes start afresh at the next plan, their scenes and goals.
        self._batch_noise: jax.Array | None = (
            jnp.stack([self._noise] * self.episodes) if self.episodes > 1 else None)
        self._batch_plan: WarmStart | None = None
        self._fresh = np.ones(self.episodes, dtype=bool)
        self._scenes: list[np.ndarray | None] = [None] * self.episodes
        self._goals: tuple[np.ndarray, jax.Array] | None = None
        self._batch_updates: dict[tuple[bool, int], Any] = {}
        self._splice: Any = None  # jitted: fresh warm starts spliced into the kept ones
        self._initial: Any = None  # jitted: every episode's first warm start
        self.last_batch: BatchDiagnostics | None = None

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

    def reset(self, seed: int | None = None, *, episode: int | None = None) -> None:
        """Forget every slot's warm start and rule state; with a seed, redraw the noise.

        ``episode`` (planners with ``episodes`` E > 1): forget episode ``episode``'s (0..E-1)
        only, and with a seed redraw its noise only, as a lone planner's ``reset(seed)``."""
        if seed is not None and (not isinstance(seed, int | np.integer)
                                 or isinstance(seed, bool | np.bool_) or seed < 0):
            raise ValueError(f"seed must be a non-negative int (NumPy's seed range) or "
                             f"None, got {seed!r}")
        if episode is not None:
            if (isinstance(episode, bool) or not isinstance(episode, int | np.integer)
                    or not 0 <= episode < self.episodes):
                raise ValueError(f"episode must be an int in 0..{self.episodes - 1} (this "
                                 f"planner plans episodes={self.episodes}), got {episode!r}")
            if self.episodes == 1:
                self.reset(seed)
                return
            self._fresh[episode] = True
            if seed is not None:
                assert self._batch_noise is not None
                self._batch_noise = self._batch_noise.at[episode].set(self._draw_noise(seed))
            return
        self._plans.clear()
        self._fresh[:] = True
        if seed is not None:
            self._noise = self._draw_noise(seed)
            if self._batch_noise is not None:
                self._batch_noise = jnp.stack([self._noise] * self.episodes)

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

    @staticmethod
    def _handed_to_jax(traj: Trajectory) -> Trajectory:
        """``traj`` with its NumPy arrays (the ``mujoco`` engine's strided float64 views)
        made contiguous in JAX's float dtype, values unchanged: JAX converts such arrays
        element by element, ~15x slower than NumPy's cast (4 ms of a 30 ms PointNav plan at
        K 1024); a contiguous array of its own dtype it takes as it is."""
        if not isinstance(traj.qpos, np.ndarray):
            return traj  # already on the device (mjx, warp)

        def cast(x: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(x, dtype=jax.dtypes.canonicalize_dtype(x.dtype))

        return dataclasses.replace(traj, qpos=cast(traj.qpos), qvel=cast(traj.qvel),
                                   sensordata=cast(traj.sensordata))

    def _check_obs(self, obs: Any) -> np.ndarray:
        obs = as_observation(obs)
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
            out = self._jitted(False, i + 1)(self._handed_to_jax(traj), current.controls,
                                             self._goal[1], current.state, self._noise)
            current = WarmStart(out["next_controls"], out["next_state"])
        t = time.perf_counter()
        traj = self.engine.rollout(state, current.controls)
        # Engines on MuJoCo C hand over its warnings instead of printing K of them.
        mujoco_warnings: tuple[str, ...] = getattr(self.engine, "last_warnings", ())
        if timer is not None:
            t = mark(timer, "rollout", t)
        out = self._jitted(True, 0)(self._handed_to_jax(traj), current.controls, self._goal[1],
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

    # ------------------------------------------------------------------ several episodes

    def _batched_update_fn(self, traj: Trajectory, controls: jax.Array, goals: jax.Array,
                           state: Any, noise: jax.Array, *, final: bool,
                           next_iteration: int) -> dict[str, jax.Array]:
        """:meth:`_update_fn` of each of the E episodes in one function: ``traj`` (E K, T, ...)
        as the engine returned it, controls (E, K, T, nu), goals (E, goal_dim), the rule states
        stacked (E, ...), noise (E, K, T, nu) -> the same outputs stacked with a leading E.

        E copies of the one-episode update side by side, not ``jax.vmap``: vmap turns
        reductions such as MPPI's weighted sum into batched ones that XLA rounds otherwise
        (1e-7 in the actions on CPU, which an episode amplifies), while each copy is the
        graph a lone planner compiles: the tests find every episode's actions and plans equal
        to a separate run's bit for bit (a diagnostic such as the ESS may differ in its last
        bit where XLA fuses across the copies). Still one jitted call and one device round
        trip for all E; compiling it takes about E times as long as the one-episode update
        (once per planner)."""
        e = self.episodes
        grouped = jax.tree.map(lambda x: x.reshape(e, x.shape[0] // e, *x.shape[1:]), traj)
        one = functools.partial(self._update_fn, final=final, next_iteration=next_iteration)
        outs = [one(jax.tree.map(lambda x, i=i: x[i], grouped), controls[i], goals[i],
                    jax.tree.map(lambda x, i=i: x[i], state), noise[i]) for i in range(e)]
        return jax.tree.map(lambda *xs: jnp.stack(xs), *outs)

    def _batched_jitted(self, final: bool, next_iteration: int) -> Any:
        key = (final, next_iteration)
        if key not in self._batch_updates:
            fn = functools.partial(self._batched_update_fn, final=final,
                                   next_iteration=next_iteration)
            self._batch_updates[key] = jit_update(fn, self._device, pinned=self._pinned,
                                                  command_buffers=self._command_buffers)
        return self._batch_updates[key]

    def _initial_batch(self, noise: jax.Array) -> tuple[jax.Array, Any]:
        """Every episode's first warm start, stacked: (E, K, T, nu) controls and (E, ...) rule
        states; episode e's as :meth:`_initial_warm_start` makes it from its noise
        ``noise[e]``."""
        def one(noise_e: jax.Array) -> tuple[jax.Array, Any]:
            state = self.init_state(noise_e.dtype)
            plan = jnp.zeros((self.config.horizon, self.nu), noise_e.dtype)
            scale = self.noise_scale(state, 0)
            scaled = noise_e if scale is None else noise_e * scale
            return perturb(plan, scaled, self.low, self.high, self._brake_index), state

        return jax.vmap(one)(noise)

    def _batch_warm_start(self) -> WarmStart:
        """The warm starts of this plan: the kept ones, with the episodes marked fresh (reset,
        or no finite rollout last time) starting afresh; one jitted call."""
        assert self._batch_noise is not None
        if self._splice is None:
            def splice(fresh: jax.Array, kept: tuple[jax.Array, Any], noise: jax.Array
                       ) -> tuple[jax.Array, Any]:
                initial = self._initial_batch(noise)

                def pick(new: jax.Array, old: jax.Array) -> jax.Array:
                    mask = fresh.reshape(fresh.shape + (1,) * (old.ndim - 1))
                    return jnp.where(mask, new, old)

                return jax.tree.map(pick, initial, kept)

            self._splice = jax.jit(splice)
            self._initial = jax.jit(self._initial_batch)
        if self._batch_plan is None:
            current = WarmStart(*self._initial(self._batch_noise))
        elif self._fresh.any():
            kept = (self._batch_plan.controls, self._batch_plan.state)
            current = WarmStart(*self._splice(jnp.asarray(self._fresh), kept,
                                              self._batch_noise))
        else:
            current = self._batch_plan
        self._fresh[:] = False
        return current

    def _check_batch(self, obs: Any) -> np.ndarray:
        obs = as_observation(obs)
        e, dim = self.episodes, self.task.obs_dim
        if obs.shape != (e, dim):
            raise ValueError(
                f"observation batch has shape {obs.shape}, expected (episodes, obs_dim) = "
                f"({e}, {dim}): this {type(self).__name__} plans episodes={e} together, one "
                "row each; build it with episodes equal to the number of worlds")
        if not np.all(np.isfinite(obs)):
            rows, cols = np.nonzero(~np.isfinite(obs))
            raise ValueError(f"observation batch holds NaN or inf in row(s) "
                             f"{sorted(set(rows.tolist()))} (indices {cols.tolist()}): that "
                             "world's state estimate is broken; reset it")
        return obs

    def act_batch(self, obs: Any, episode_start: Any = None) -> np.ndarray:
        """(E, nu) actions for the E episodes' observations (E, obs_dim), all planned in one
        engine call (``episodes`` E as built; with E = 1 the same as ``act(obs[0])``).

        ``episode_start`` (E,) bool: the episodes starting anew (their warm start forgotten
        first, as ``reset(episode=e)``)."""
        self._check_open()
        obs = self._check_batch(obs)
        e = self.episodes
        starts = (np.zeros(e, bool) if episode_start is None
                  else np.asarray(episode_start, dtype=bool))
        if starts.shape != (e,):
            raise ValueError(f"episode_start has shape {starts.shape}, expected ({e},): one "
                             "flag per episode")
        if e == 1:
            if starts[0]:
                self._plans.pop(0, None)
            return self._plan(obs[0], slot=0)[None]
        self._fresh |= starts
        return self._plan_batch(obs)

    def _plan_batch(self, obs: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        e, k, t_h, nu = self.episodes, self.config.num_samples, self.config.horizon, self.nu
        parts = [self.task.split_obs(row) for row in obs]
        for i, p in enumerate(parts):
            seen = self._scenes[i]
            if p.scene.size and (seen is None or not np.array_equal(p.scene, seen)):
                self.engine.set_group_fields(i, self.task.scene_edits(self.engine.model,
                                                                      p.scene))
                self._scenes[i] = p.scene.copy()
        goals = np.stack([p.goal for p in parts])
        if self._goals is None or not np.array_equal(goals, self._goals[0]):
            self._goals = (goals, jnp.asarray(goals))
        state = State(np.stack([p.qpos for p in parts]), np.stack([p.qvel for p in parts]))
        current = self._batch_warm_start()
        noise = self._batch_noise

        def rollout(controls: jax.Array) -> Trajectory:
            return self.engine.rollout(state, controls.reshape(e * k, t_h, nu))

        for i in range(self.iterations - 1):
            traj = rollout(current.controls)
            out = self._batched_jitted(False, i + 1)(
                self._handed_to_jax(traj), current.controls, self._goals[1], current.state,
                noise)
            current = WarmStart(out["next_controls"], out["next_state"])
        traj = rollout(current.controls)
        mujoco_warnings: tuple[str, ...] = getattr(self.engine, "last_warnings", ())
        out = self._batched_jitted(True, 0)(self._handed_to_jax(traj), current.controls,
                                            self._goals[1], current.state, noise)
        # One transfer for all E: (E, nu + 7 + T nu) actions, scalars and plans.
        host = np.asarray(jax.device_get(out["host"]), dtype=np.float64)
        actions = host[:, :nu].copy()
        plans = host[:, nu + 7:].reshape(e, t_h, nu).copy()
        for i in range(e):
            num_finite, num_diverged, num_rolled = map(int, host[i, nu + 4:nu + 7])
            if num_finite == 0:
                why = no_finite_rollout(self.name, self.config.state_bound,
                                        num_diverged == num_rolled, parts[i].qvel)
                warnings.warn(f"episode {i}: {why}. Returning the brake action and resetting "
                              "its plan.", RuntimeWarning, stacklevel=3)
                actions[i] = np.clip(np.zeros(nu), self.low, self.high)
                plans[i] = np.tile(actions[i], (t_h, 1))
                self._fresh[i] = True  # its next plan starts from a fresh warm start
        self._batch_plan = WarmStart(out["next_controls"], out["next_state"])
        self.last = None
        self.last_batch = BatchDiagnostics(
            host=host, plans=plans, plan_time_s=time.perf_counter() - start,
            num_warnings=len(mujoco_warnings), out=out, controls=current.controls,
            rollouts=traj, nu=nu)
        if mujoco_warnings and not self._warned_mujoco:
            self._warned_mujoco = True
            warnings.warn(
                f"MuJoCo warned {len(mujoco_warnings)} times in this plan's "
                f"{e} x {k} rollouts (once per rollout and kind; the first: "
                f"{mujoco_warnings[0]!r}). Shown once for this agent: later plans count them "
                "in agent.last_batch[e].num_warnings", RuntimeWarning, stacklevel=3)
        return actions.astype(np.float32)

    def act(self, obs: Any) -> np.ndarray:
        """(nu,) action for one observation (obs_dim,) (a planner of one episode)."""
        self._check_open()
        if self.episodes > 1:
            raise ValueError(f"this {type(self).__name__} plans episodes={self.episodes} in one "
                             f"call: pass all {self.episodes} observations to "
                             "act_batch(obs_batch) or predict(obs_batch); build it with "
                             "episodes=1 to act on one")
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
        With ``episodes`` E > 1 the batch must have E rows (a vector env of E worlds): they are
        planned in one engine call (:meth:`act_batch`). With E = 1 the rows are planned one
        after the other, one engine call each. The planner is deterministic given its seed, so
        ``deterministic`` changes nothing.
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

