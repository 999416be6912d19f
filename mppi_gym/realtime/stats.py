"""What a real-time run measured: per episode (:class:`EpisodeRecord`) and over a run
(:func:`summarize_realtime`): the planner's achieved rate and deadline misses, the world's
brake steps, observation-to-action latency, and the task's success and metrics."""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["EpisodeRecord", "percentiles_ms", "summarize_realtime"]


def percentiles_ms(seconds: Sequence[float]) -> dict[str, float]:
    """``{"median", "p99", "max", "count"}`` of durations in seconds, as milliseconds
    (NaN without any)."""
    x = np.asarray(seconds, dtype=float) * 1e3
    if not x.size:
        return {"median": math.nan, "p99": math.nan, "max": math.nan, "count": 0}
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)),
            "max": float(x.max()), "count": int(x.size)}


def _numeric(info: Mapping[str, Any]) -> dict[str, float]:
    return {k: float(v) for k, v in info.items()
            if isinstance(v, bool | int | float | np.bool_ | np.integer | np.floating)}


@dataclasses.dataclass
class EpisodeRecord:
    """One real-time episode.

    Attributes:
        seed, rate_hz (planner), dt (the world's control step, s).
        steps, episode_return, is_success, metrics: the world's (the last step's numeric
            ``info``).
        start_time, end_time: the world's clock (perf_counter s) from the first plan on.
        ticks: planner ticks since the world started; late_plans (done after their
            deadline), skipped_ticks (passed while a plan ran), idle_ticks (no new
            observation), no_plan (the planner returned none, e.g. the bridge timed out).
        brakes: world steps that got the brake, by why (``timeout``, ``exhausted``).
        world_late_steps: world steps that began more than a control step late.
        act_s: each plan's planning time, s (the first plan of the episode, made before the
            world starts, left out); plan_latency_s: observation taken -> plan ready;
            latency_s: observation taken -> the first world step acting on its plan.
    """

    seed: int
    rate_hz: float
    dt: float
    steps: int = 0
    episode_return: float = 0.0
    is_success: bool = False
    metrics: dict[str, float] = dataclasses.field(default_factory=dict)
    start_time: float = math.nan
    end_time: float = math.nan
    ticks: int = 0
    late_plans: int = 0
    skipped_ticks: int = 0
    idle_ticks: int = 0
    no_plan: int = 0
    brakes: collections.Counter[str] = dataclasses.field(default_factory=collections.Counter)
    world_late_steps: int = 0
    act_s: list[float] = dataclasses.field(default_factory=list)
    plan_latency_s: list[float] = dataclasses.field(default_factory=list)
    latency_s: list[float] = dataclasses.field(default_factory=list)
    diagnostics: list[dict[str, float]] = dataclasses.field(default_factory=list)

    def step(self, info: Mapping[str, Any], reward: float) -> None:
        """Count a world step and keep its ``info``."""
        self.steps += 1
        self.episode_return += reward
        self.is_success = bool(info.get("is_success", False))
        self.metrics = _numeric(info)

    def plan(self, act_s: float, latency_s: float, diagnostics: Mapping[str, float]) -> None:
        """Count a plan made while the world ran."""
        self.act_s.append(act_s)
        self.plan_latency_s.append(latency_s)
        self.diagnostics.append(dict(diagnostics))

    @property
    def plans(self) -> int:
        return len(self.act_s)

    @property
    def missed(self) -> int:
        """Deadline misses: late plans plus skipped ticks."""
        return self.late_plans + self.skipped_ticks

    @property
    def wall_s(self) -> float:
        return self.end_time - self.start_time

    def summary(self) -> dict[str, Any]:
        """One JSON row: outcome, counts and the latency percentiles of the episode."""
        return {
            "seed": self.seed, "steps": self.steps, "is_success": self.is_success,
            "return": self.episode_return, "wall_s": self.wall_s,
            "sim_s": self.steps * self.dt, "plans": self.plans, "ticks": self.ticks,
            "missed": self.missed, "late_plans": self.late_plans,
            "skipped_ticks": self.skipped_ticks, "idle_ticks": self.idle_ticks,
            "no_plan": self.no_plan, "brake_steps": sum(self.brakes.values()),
            "brakes": dict(self.brakes), "world_late_steps": self.world_late_steps,
            "act_ms": percentiles_ms(self.act_s),
            "latency_ms": percentiles_ms(self.latency_s), **self.metrics,
        }


def summarize_realtime(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """A run's figures: success; the planner's achieved rate (plans per second of world
    time), deadline misses (count and fraction of ticks), late / skipped / idle ticks; the
    world's achieved step rate, brake steps and late steps; latency and act-time percentiles
    [ms] over every plan of every episode; the mean of each metric over the episodes."""
    if not records:
        raise ValueError("no episodes to summarize")
    wall = sum(r.wall_s for r in records)
    steps = sum(r.steps for r in records)
    ticks = sum(r.ticks for r in records)
    missed = sum(r.missed for r in records)
    plans = sum(r.plans for r in records)
    brakes: collections.Counter[str] = collections.Counter()
    for r in records:
        brakes.update(r.brakes)
    keys = sorted({k for r in records for k in r.metrics})
    metrics = {}
    for key in keys:
        v = np.array([r.metrics.get(key, math.nan) for r in records], dtype=float)
        v = v[np.isfinite(v)]
        metrics[key] = float(v.mean()) if v.size else math.nan
    return {
        "episodes": len(records),
        "successes": int(sum(r.is_success for r in records)),
        "success_rate": float(np.mean([r.is_success for r in records])),
        "wall_s": wall,
        "planner": {
            "rate_hz": records[0].rate_hz, "achieved_rate_hz": plans / wall if wall else 0.0,
            "plans": plans, "ticks": ticks, "missed": missed,
            "missed_fraction": missed / ticks if ticks else 0.0,
            "late_plans": sum(r.late_plans for r in records),
            "skipped_ticks": sum(r.skipped_ticks for r in records),
            "idle_ticks": sum(r.idle_ticks for r in records),
            "no_plan": sum(r.no_plan for r in records),
        },
        "world": {
            "dt": records[0].dt, "steps": steps,
            "achieved_rate_hz": steps / wall if wall else 0.0,
            "brake_steps": sum(brakes.values()), "brakes": dict(brakes),
            "late_steps": sum(r.world_late_steps for r in records),
        },
        "latency_ms": percentiles_ms([x for r in records for x in r.latency_s]),
        "plan_latency_ms": percentiles_ms([x for r in records for x in r.plan_latency_s]),
        "act_ms": percentiles_ms([x for r in records for x in r.act_s]),
        "samples": _samples_rolled([d for r in records for d in r.diagnostics]),
        "metrics": metrics,
    }


def _samples_rolled(diagnostics: Sequence[Mapping[str, float]]) -> dict[str, Any]:
    """How many of the K samples the plans rolled out (an engine's time budget may leave some
    out): K, the median and least number, and the fraction of plans short of K; empty where
    the planner does not report them (e.g. an older bridge server)."""
    counts = np.array([(d["num_rolled"], d["num_samples"]) for d in diagnostics
                       if "num_rolled" in d and "num_samples" in d], dtype=float)
    if not counts.size:
        return {}
    rolled, k = counts[:, 0], int(counts[:, 1].max())
    return {"num_samples": k, "median": float(np.median(rolled)), "min": int(rolled.min()),
            "short_fraction": float(np.mean(rolled < k))}
