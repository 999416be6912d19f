"""The one evaluation loop: any policy with ``act(obs)`` on any registered id, seeded episodes.

MPPI and RL baselines go through the same loop, so their numbers compare on the same ids.
:func:`run_episodes_batched` is it for a planner of E episodes per call (``episodes=E``): E
worlds in lockstep, each episode's result the one :func:`run_episode` gives its seed.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import gymnasium as gym
import numpy as np


class Policy(Protocol):
    def act(self, obs: np.ndarray) -> np.ndarray: ...

    def reset(self, seed: int | None = None) -> None: ...


class BatchPolicy(Protocol):
    """A policy that plans E episodes at once (a sampling planner built with ``episodes=E``)."""

    episodes: int

    def act_batch(self, obs: np.ndarray, episode_start: Any = None) -> np.ndarray: ...

    def reset(self, seed: int | None = None, *, episode: int | None = None) -> None: ...


class StepRecorder(Protocol):
    """What :func:`run_episode` tells an optional per-step recorder (paths, cost terms, frames,
    planner diagnostics): the same loop records what it runs, there is no second loop.

    ``on_reset`` comes after ``env.reset`` and ``policy.reset`` with the first observation
    (obs_dim,); ``on_step`` after every ``env.step`` with the action (nu,) just applied (the
    policy still holds what it computed for it, e.g. ``agent.last``), the new observation, the
    reward and the step's ``info``; ``on_end`` with the episode's result.
    """

    def on_reset(self, env: gym.Env, obs: np.ndarray, info: dict[str, Any], seed: int) -> None:
        ...

    def on_step(self, env: gym.Env, policy: Policy, action: np.ndarray, obs: np.ndarray,
                reward: float, info: dict[str, Any]) -> None: ...

    def on_end(self, result: EpisodeResult) -> None: ...


@dataclasses.dataclass
class EpisodeResult:
    """One episode: its seed, outcome, the last step's numeric ``info`` and act times."""

    seed: int
    steps: int
    is_success: bool
    episode_return: float
    metrics: dict[str, float]
    act_times_s: list[float]

    def summary(self) -> dict[str, Any]:
        times = np.asarray(self.act_times_s)
        return {
            "seed": self.seed, "steps": self.steps, "is_success": self.is_success,
            "return": self.episode_return, **self.metrics,
            "act_ms_median": float(np.median(times) * 1e3) if times.size else math.nan,
        }


def _numeric(info: dict[str, Any]) -> dict[str, float]:
    out = {}
    for key, value in info.items():
        if isinstance(value, (bool, np.bool_, int, float, np.integer, np.floating)):
            out[key] = float(value)
    return out


def run_episode(env: gym.Env, policy: Policy, seed: int,
                recorder: StepRecorder | None = None) -> EpisodeResult:
    """Run one episode from ``env.reset(seed=seed)`` until it terminates or is truncated;
    ``recorder`` (optional) sees the reset, every step and the result."""
    obs, reset_info = env.reset(seed=seed)
    policy.reset()
    if recorder is not None:
        recorder.on_reset(env, obs, reset_info, seed)
    total, steps, times = 0.0, 0, []
    info: dict[str, Any] = {}
    while True:
        start = time.perf_counter()
        action = policy.act(obs)
        times.append(time.perf_counter() - start)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        steps += 1
        if recorder is not None:
            recorder.on_step(env, policy, action, obs, float(reward), info)
        if terminated or truncated:
            break
    result = EpisodeResult(seed, steps, bool(info.get("is_success", False)), total,
                           _numeric(info), times)
    if recorder is not None:
        recorder.on_end(result)
    return result


def run_episodes(
    env: gym.Env | str,
    policy: Policy,
    episodes: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    progress: Callable[[int, EpisodeResult], None] | None = None,
    recorder: StepRecorder | None = None,
) -> list[EpisodeResult]:
    """Episodes ``seed, seed + 1, ...`` of a world; ``progress(i, result)`` after each.

    ``env``: a world (left open) or a registered id, made with ``env_kwargs`` (and closed).
    ``recorder``: passed to :func:`run_episode` for every episode.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    owned = isinstance(env, str)
    if isinstance(env, str):
        env = gym.make(env, **(env_kwargs or {}))
    elif env_kwargs:
        raise ValueError("env_kwargs apply to an env id, not to a world already made")
    results = []
    try:
        for i in range(episodes):
            # Without a recorder, the call is the three-argument one it has always been.
            result = (run_episode(env, policy, seed + i) if recorder is None
                      else run_episode(env, policy, seed + i, recorder))
            results.append(result)
            if progress is not None:
                progress(i, result)
    finally:
        if owned:
            env.close()
    return results


class _EpisodeView:
    """What a recorder of one world sees as the policy: episode ``index``'s diagnostics as
    ``last`` (the planner's ``last_batch[index]``)."""

    def __init__(self, policy: Any, index: int) -> None:
        self._policy, self._index = policy, index

    @property
    def last(self) -> Any:
        batch = getattr(self._policy, "last_batch", None)
        return None if batch is None else batch[self._index]

    def act(self, obs: np.ndarray) -> np.ndarray:
        raise RuntimeError("a recorder of run_episodes_batched reads the policy's diagnostics; "
                           "the episodes are planned by the loop, all together")

    def reset(self, seed: int | None = None) -> None:
        raise RuntimeError("a recorder of run_episodes_batched cannot reset the policy")


def run_episodes_batched(
    env: str | Callable[[], gym.Env],
    policy: BatchPolicy,
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
    progress: Callable[[int, EpisodeResult], None] | None = None,
    recorders: Sequence[StepRecorder] | None = None,
    step_threads: int | None = None,
) -> list[EpisodeResult]:
    """Episodes of ``seeds`` on E = ``policy.episodes`` worlds stepped in lockstep, all E
    planned in one ``policy.act_batch`` call per step.

    The E worlds' ``step`` calls run on ``step_threads`` threads (default: min(E, CPU cores);
    MuJoCo releases the GIL while it steps, and the worlds are independent, so the results are
    the same on any number of threads).

    Each world runs its episodes one after the other, as :func:`run_episode` does: reset with
    the seed, ``policy.reset(episode=e)``, act and step until terminated or truncated. A world
    whose episode ends takes the next seed not yet started; once none is left it idles (its
    row planned from its last reset's observation, the action dropped) until every episode
    has ended. With a deterministic world and planner every episode's result equals
    :func:`run_episode`'s for its seed, wherever and whenever it ran, except ``act_times_s``:
    each step records the time of the whole batched call (E episodes planned in it).

    Args:
        env: a registered id (made E times with ``env_kwargs``) or a function that makes one
            world; the E worlds are closed at the end.
        policy: a planner with ``episodes`` E >= 1 (``act_batch``, ``reset(episode=e)``).
        seeds: the episodes' seeds (at least one); the results come in this order.
        progress: ``progress(i, result)`` for ``seeds[i]``'s episode, called in seed order
            (an episode that ends before an earlier seed's waits for it).
        recorders: one :class:`StepRecorder` per world (E), or None; world e's sees its own
            episodes, with the policy's ``last`` being its episode's diagnostics.

    Returns:
        one :class:`EpisodeResult` per seed, in the order of ``seeds``.
    """
    count = getattr(policy, "episodes", None)
    if not isinstance(count, int) or not hasattr(policy, "act_batch"):
        raise TypeError(f"run_episodes_batched needs a policy that plans several episodes in "
                        f"one call (a sampling planner with episodes=E), got {policy!r}")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds is empty: run_episodes_batched needs at least one seed")
    threads = min(count, os.cpu_count() or 1) if step_threads is None else step_threads
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"step_threads must be an int >= 1, got {step_threads!r}")
    if recorders is not None and len(recorders) != count:
        raise ValueError(f"recorders has {len(recorders)} entries, expected one per world "
                         f"(the policy's episodes={count})")
    if isinstance(env, str):
        env_id, kwargs = env, dict(env_kwargs or {})

        def make() -> gym.Env:
            return gym.make(env_id, **kwargs)
    elif env_kwargs:
        raise ValueError("env_kwargs apply to an env id, not to a function that makes worlds")
    else:
        make = env
    worlds: list[gym.Env] = []
    try:
        for _ in range(count):
            worlds.append(make())
        with ThreadPoolExecutor(threads) as pool:
            return _lockstep(worlds, policy, seeds, progress, recorders, pool)
    finally:
        for world in worlds:
            world.close()


@dataclasses.dataclass
class _Running:
    """One world's episode in progress."""

    index: int  # into seeds
    seed: int
    first_obs: np.ndarray
    total: float = 0.0
    steps: int = 0
    times: list[float] = dataclasses.field(default_factory=list)


def _lockstep(worlds: Sequence[gym.Env], policy: BatchPolicy, seeds: list[int],
              progress: Callable[[int, EpisodeResult], None] | None,
              recorders: Sequence[StepRecorder] | None,
              pool: ThreadPoolExecutor) -> list[EpisodeResult]:
    queue = list(enumerate(seeds))
    running: list[_Running | None] = [None] * len(worlds)
    obs: list[np.ndarray] = [np.empty(0)] * len(worlds)
    results: dict[int, EpisodeResult] = {}
    reported = 0

    def start(e: int) -> None:
        index, seed = queue.pop(0)
        first, info = worlds[e].reset(seed=seed)
        policy.reset(episode=e)
        if recorders is not None:
            recorders[e].on_reset(worlds[e], first, info, seed)
        running[e] = _Running(index, seed, np.asarray(first).copy())
        obs[e] = first

    for e in range(len(worlds)):
        if queue:
            start(e)
        else:  # more worlds than seeds: this one idles from the start, on world 0's first
            first = running[0]
            assert first is not None  # seeds is not empty: world 0 has started
            obs[e] = first.first_obs
    while any(r is not None for r in running):
        began = time.perf_counter()
        actions = policy.act_batch(np.stack(obs))
        elapsed = time.perf_counter() - began
        active = [e for e, episode in enumerate(running) if episode is not None]
        stepped = dict(zip(active, pool.map(lambda e, a: worlds[e].step(a), active,
                                            [actions[e] for e in active]), strict=True))
        for e, episode in enumerate(running):
            if episode is None:
                continue
            episode.times.append(elapsed)
            new, reward, terminated, truncated, info = stepped[e]
            episode.total += float(reward)
            episode.steps += 1
            obs[e] = new
            if recorders is not None:
                recorders[e].on_step(worlds[e], _EpisodeView(policy, e), actions[e], new,
                                     float(reward), info)
            if not (terminated or truncated):
                continue
            result = EpisodeResult(episode.seed, episode.steps,
                                   bool(info.get("is_success", False)), episode.total,
                                   _numeric(info), episode.times)
            if recorders is not None:
                recorders[e].on_end(result)
            results[episode.index] = result
            if queue:
                start(e)
            else:  # idle: planned from a finite observation, its actions dropped
                running[e] = None
                obs[e] = episode.first_obs
        while progress is not None and reported in results:
            progress(reported, results[reported])
            reported += 1
    return [results[i] for i in range(len(seeds))]


def summarize(results: Sequence[EpisodeResult], skip_first_act: bool = True) -> dict[str, Any]:
    """Success count and mean/std of every metric; act time median, mean and percentiles
    (p50, p95, p99, in ms) over all steps.

    The very first ``act`` of a run includes JIT compilation, so it is left out of the timing
    unless ``skip_first_act`` is False.
    """
    times = np.concatenate([np.asarray(r.act_times_s) for r in results])
    if skip_first_act and times.size > 1:
        times = times[1:]
    keys = sorted({k for r in results for k in r.metrics})
    metrics = {}
    for key in keys:
        values = np.array([r.metrics.get(key, math.nan) for r in results], dtype=float)
        finite = values[np.isfinite(values)]
        metrics[key] = {
            "mean": float(finite.mean()) if finite.size else math.nan,
            "std": float(finite.std()) if finite.size else math.nan,
            "count": int(finite.size),
        }
    return {
        "episodes": len(results),
        "successes": int(sum(r.is_success for r in results)),
        "success_rate": float(np.mean([r.is_success for r in results])),
        "metrics": metrics,
        "act_ms": {
            "median": float(np.median(times) * 1e3),
            "p50": float(np.percentile(times, 50) * 1e3),
            "p95": float(np.percentile(times, 95) * 1e3),
            "p99": float(np.percentile(times, 99) * 1e3),
            "mean": float(times.mean() * 1e3),
            "count": int(times.size),
        },
    }


def results_record(env_id: str, results: Sequence[EpisodeResult],
                   **fields: Any) -> dict[str, Any]:
    """What an evaluation of any policy on ``env_id`` reports: ``fields`` (the policy and its
    settings), the summary (None before the first episode) and every episode; MPPI runs and
    the RL baselines alike."""
    return {"env_id": env_id, **fields, "summary": summarize(results) if results else None,
            "episodes": [r.summary() for r in results]}


def run_record(env_id: str, env_kwargs: dict[str, Any], agent: Any,
               results: Sequence[EpisodeResult]) -> dict[str, Any]:
    """What one run of MPPI on ``env_id`` reports: engine and its settings, MPPI settings, the
    planner's model options, physics steps per control step and randomization ranges, the
    summary and every episode (``mppi-gym run --json``); ``cost_weights``: the planner's
    task's weights, which the other settings do not show."""
    planner = agent.task.planner
    rule = getattr(agent, "planner_settings", None)
    return results_record(
        env_id, results, env_kwargs=env_kwargs, engine=agent.engine_name,
        planner={"name": getattr(type(agent), "name", type(agent).__name__),
                 "settings": dataclasses.asdict(rule) if rule is not None else {}},
        cost_weights=dataclasses.asdict(agent.task.weights),
        engine_settings=dataclasses.asdict(agent.engine.settings),
        config=dataclasses.asdict(agent.config),
        planner_model={"options": dict(planner.options), "compiler": dict(planner.compiler),
                       "substeps": agent.task.planner_substeps},
        planner_randomization=dataclasses.asdict(agent.randomization))


def episode_differences(reference: Sequence[dict[str, Any]], run: Sequence[dict[str, Any]],
                        rtol: float = 1e-9, atol: float = 1e-12) -> list[str]:
    """Where two reports' episodes (``record["episodes"]``) differ, one line each; empty when
    the same seeds gave the same results. Act times are measurements, not results: ignored."""
    if len(reference) != len(run):
        return [f"{len(reference)} episodes in the reference, {len(run)} in the run"]
    out = []
    for ref, new in zip(reference, run, strict=True):
        keys = {k for k in set(ref) | set(new)
                if not (k.startswith("act_ms") or k == "first_act_ms")}
        for key in sorted(keys):
            a, b = ref.get(key), new.get(key)
            if a is None and b is None:
                continue  # a field neither has (eval's rows give every key to every row)
            if a is None or b is None:
                out.append(f"seed {ref.get('seed')}: {key} only in {'run' if a is None else 'ref'}")
            elif not (isinstance(a, int | float) and isinstance(b, int | float)):
                if a != b:  # a label, a path: equal or not
                    out.append(f"seed {ref.get('seed')}: {key} {a!r} != {b!r}")
            elif not math.isclose(float(a), float(b), rel_tol=rtol, abs_tol=atol):
                out.append(f"seed {ref.get('seed')}: {key} {a!r} != {b!r}")
    return out
