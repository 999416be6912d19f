"""The one evaluation loop: any policy with ``act(obs)`` on any registered id, seeded episodes.

MPPI and RL baselines go through the same loop, so their numbers compare on the same ids.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np


class Policy(Protocol):
    def act(self, obs: np.ndarray) -> np.ndarray: ...

    def reset(self, seed: int | None = None) -> None: ...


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
