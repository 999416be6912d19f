"""Several episodes per engine call: the part of :class:`~mppi_gym.planners.SamplingPlanner`
that plans E independent episodes (``episodes=E``) in one call of E x K rollouts.

The engine (one with ``supports_groups``: mujoco) is built for E x K rollouts in E row groups,
group e (rows e K .. e K + K - 1) rolling out of episode e's state on its own copies of the V
variants, with episode e's scene edits. Each episode has its own noise (drawn as a lone planner
with its seed would: the config's seed, or ``reset(seed, episode=e)``'s), warm start and rule
state; after the rollout each episode's rows go through the lone planner's own jitted update
(:meth:`EpisodeBatch._batched_update`), E calls of one compiled function.
:meth:`EpisodeBatch.act_batch` (and ``predict`` with E rows) plans all E observations
(E, obs_dim) at once; episode e's actions equal, bit for bit, those of a planner with
``episodes=1`` run on episode e alone (the mujoco engine is deterministic). ``act`` is for
E = 1 only; ``last_batch`` holds each episode's diagnostics (``last`` is None after a batched
plan). The mjx and warp engines plan one episode per call and refuse E > 1.
"""

from __future__ import annotations

import dataclasses
import functools
import time
import warnings
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.engines import Engine, State, Trajectory
from mppi_gym.planners.formulas import perturb
from mppi_gym.planners.jit import jit_update
from mppi_gym.planners.plan import BatchDiagnostics, WarmStart
from mppi_gym.planners.support import as_observation, handed_to_jax, no_finite_rollout
from mppi_gym.settings import MPPIConfig
from mppi_gym.tasks.base import Task

__all__ = ["EpisodeBatch", "engine_groups", "episode_count"]


def episode_count(episodes: Any) -> int:
    """``episodes`` as an int >= 1; a ValueError naming any other value."""
    if (isinstance(episodes, bool) or not isinstance(episodes, int | np.integer)
            or episodes < 1):
        raise ValueError(f"episodes must be an int >= 1 (episodes planned in one engine "
                         f"call), got {episodes!r}")
    return int(episodes)


def engine_groups(episodes: int, engine_cls: type[Engine], name: str) -> dict[str, int]:
    """The engine's keyword for E episodes: ``{"groups": E}`` for E > 1 (engines that plan one
    episode per call need not take the keyword), a ValueError where the engine cannot."""
    if episodes > 1 and not engine_cls.supports_groups:
        raise ValueError(f"episodes={episodes}: the {name!r} engine plans one episode per "
                         "call; use engine='mujoco' or 'warp' to plan several episodes in one "
                         "call, or episodes=1")
    return {"groups": episodes} if episodes > 1 else {}


class EpisodeBatch:
    """The batched path of a sampling planner (see the module's docstring), and ``reset``,
    which forgets one episode or all. Mixed into ``SamplingPlanner``, whose attributes and
    methods below it uses."""

    episodes: int
    task: Task
    config: MPPIConfig
    engine: Engine
    name: ClassVar[str]
    nu: int
    low: jax.Array
    high: jax.Array
    iterations: int
    last: Any
    _noise: jax.Array
    _plans: dict[int, WarmStart]
    _brake_index: Any
    _device: Any
    _pinned: bool | None
    _updates: dict[tuple[Any, ...], Any]
    _command_buffers: bool
    _warned_mujoco: bool

    def init_state(self, dtype: Any) -> Any:
        raise NotImplementedError

    def noise_scale(self, state: Any, iteration: int) -> jax.Array | None:
        raise NotImplementedError

    def _draw_noise(self, seed: int) -> jax.Array:
        raise NotImplementedError

    def _check_open(self) -> None:
        raise NotImplementedError

    def _plan(self, obs: Any, slot: int) -> np.ndarray:
        raise NotImplementedError

    def _update_fn(self, traj: Trajectory, controls: jax.Array, goal: jax.Array, state: Any,
                   noise: jax.Array, *, final: bool, next_iteration: int) -> dict[str, jax.Array]:
        raise NotImplementedError

    def _jitted(self, final: bool, next_iteration: int) -> Any:
        raise NotImplementedError

    def _init_batch(self) -> None:
        """The batched path's state: every episode's noise (E, K, T, nu), warm starts stacked
        (E, ...), which episodes start afresh at the next plan, their scenes and goals."""
        self._batch_noise: jax.Array | None = (
            jnp.stack([self._noise] * self.episodes) if self.episodes > 1 else None)
        self._batch_plan: WarmStart | None = None
        self._fresh = np.ones(self.episodes, dtype=bool)
        self._scenes: list[np.ndarray | None] = [None] * self.episodes
        self._goals: tuple[np.ndarray, jax.Array] | None = None
        self._splice: Any = None  # jitted: fresh warm starts spliced into the kept ones
        # The E episodes' inputs split, and their outputs stacked, in one jitted call each:
        # eager JAX slices cost a dispatch apiece, E x 4 of them a plan.
        e = self.episodes
        self._unstack = jax.jit(lambda tree: [jax.tree.map(lambda x, i=i: x[i], tree)
                                              for i in range(e)])
        self._stack = jax.jit(lambda outs: jax.tree.map(lambda *xs: jnp.stack(xs), *outs))
        self._initial: Any = None  # jitted: every episode's first warm start
        self.last_batch: BatchDiagnostics | None = None

    def reset(self, seed: int | None = None, *, episode: int | None = None) -> None:
        """Forget every slot's warm start and rule state; with a seed, redraw the noise.

        ``episode`` (planners with ``episodes`` E > 1): forget episode ``episode``'s (0..E-1)
        only, and with a seed redraw its noise only, as a lone planner's ``reset(seed)``."""
        if seed is not None and (not isinstance(seed, int | np.integer)
                                 or isinstance(seed, bool | np.bool_) or seed < 0):
            raise ValueError(f"seed must be a non-negative int (NumPy's seed range) or "
                             f"None, got {seed!r}")
        if episode is not None:
            self._reset_episode(episode, seed)
            return
        self._plans.clear()
        self._fresh[:] = True
        if seed is not None:
            self._noise = self._draw_noise(seed)
            if self._batch_noise is not None:
                self._batch_noise = jnp.stack([self._noise] * self.episodes)

    def _batched_update(self, final: bool, next_iteration: int, traj: Trajectory,
                        controls: jax.Array, goals: jax.Array, state: Any,
                        noise: jax.Array) -> dict[str, jax.Array]:
        """:meth:`_update_fn` of each of the E episodes: ``traj`` (E K, T, ...) as the engine
        returned it, controls (E, K, T, nu), goals (E, goal_dim), the rule states stacked
        (E, ...), noise (E, K, T, nu) -> the same outputs stacked with a leading E.

        Each episode's rows go through the very function a lone planner compiles (same
        shapes, same executable), so its actions, plans and diagnostics equal a separate
        run's bit for bit. One function over all E (``jax.vmap``, or E copies in one jit)
        rounds otherwise: XLA fuses and splits the reductions of a bigger graph differently
        (1e-8 in PointNav's returns at K 256), which episodes then carry. On the CPU (the
        mujoco engine) E calls cost ~0.2 ms each. An engine that is not deterministic (warp,
        on a GPU, where each call is a launch) gets one vmapped update over all E instead
        (:meth:`_vmapped_update`)."""
        if not self.engine.deterministic:
            return self._vmapped_update(final, next_iteration)(traj, controls, goals, state,
                                                               noise)
        fn = self._jitted(final, next_iteration)
        traj = handed_to_jax(traj)  # one cast; its row slices are contiguous
        k = self.config.num_samples

        def rows(x: Any, i: int) -> Any:
            return None if x is None else x[i * k:(i + 1) * k]

        outs = []
        for i, (c, g, st, n) in enumerate(self._unstack((controls, goals, state, noise))):
            part = dataclasses.replace(
                traj, qpos=rows(traj.qpos, i), qvel=rows(traj.qvel, i),
                sensordata=rows(traj.sensordata, i), diverged=rows(traj.diverged, i),
                rolled=rows(traj.rolled, i))
            outs.append(fn(part, c, g, st, n))
        return self._stack(outs)

    def _vmapped_update(self, final: bool, next_iteration: int) -> Any:
        """:meth:`_update_fn` over the E episodes as one jitted ``vmap``: the same arguments
        and outputs as :meth:`_batched_update`, the (E K, T, ...) rows split inside."""
        key = ("episodes", final, next_iteration)
        if key not in self._updates:
            fn = functools.partial(self._update_fn, final=final, next_iteration=next_iteration)
            e = self.episodes

            def batched(traj: Trajectory, controls: jax.Array, goals: jax.Array, state: Any,
                        noise: jax.Array) -> dict[str, jax.Array]:
                def split(x: Any) -> Any:
                    return None if x is None else x.reshape((e, -1, *x.shape[1:]))

                parts = dataclasses.replace(
                    traj, qpos=split(traj.qpos), qvel=split(traj.qvel),
                    sensordata=split(traj.sensordata), diverged=split(traj.diverged),
                    rolled=split(traj.rolled))
                return jax.vmap(fn)(parts, controls, goals, state, noise)

            self._updates[key] = jit_update(batched, self._device, pinned=self._pinned,
                                            command_buffers=self._command_buffers)
        return self._updates[key]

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
        assert noise is not None  # E > 1 here: _init_batch stacked every episode's noise

        def rollout(controls: jax.Array) -> Trajectory:
            return self.engine.rollout(state, controls.reshape(e * k, t_h, nu))

        for i in range(self.iterations - 1):
            traj = rollout(current.controls)
            out = self._batched_update(False, i + 1, traj, current.controls,
                                       self._goals[1], current.state, noise)
            current = WarmStart(out["next_controls"], out["next_state"])
        traj = rollout(current.controls)
        mujoco_warnings: tuple[str, ...] = getattr(self.engine, "last_warnings", ())
        out = self._batched_update(True, 0, traj, current.controls, self._goals[1],
                                   current.state, noise)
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

    def _reset_episode(self, episode: int, seed: int | None) -> None:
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

    def _refuse_one_observation(self) -> None:
        if self.episodes > 1:
            raise ValueError(f"this {type(self).__name__} plans episodes={self.episodes} in one "
                             f"call: pass all {self.episodes} observations to "
                             "act_batch(obs_batch) or predict(obs_batch); build it with "
                             "episodes=1 to act on one")
