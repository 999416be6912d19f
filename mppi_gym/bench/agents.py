"""The agent benchmark: a whole MPPI iteration, ``MPPIAgent.act(obs)``, next to the bare
rollout of the same agent's engine, in the same run.

``act`` samples, rolls out, scores, weights and updates, and returns a host action, so each call
is complete when it returns. Between timed calls the world steps with the action (untimed), so
the planner sees the states it would see in an episode. The bare rollout is then timed on the
agent's own engine with the last plan's controls, from the last observed state.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import mppi_gym
from mppi_gym.bench.rollouts import RunOptions
from mppi_gym.bench.tables import agent_line
from mppi_gym.bench.timing import close_row, memory_probe, stats_ms, timed
from mppi_gym.bench.variants import EngineVariant, as_engine_input, block
from mppi_gym.engines import State
from mppi_gym.reports.report import IncrementalReport


def agent_config(mppi: Any, k: int, horizon: int | None = None) -> Any:
    """The task's MPPI settings ``mppi`` at K = ``k`` (and T = ``horizon`` if given).

    The variant count and the eta bounds shrink with a small K so that the settings stay valid
    (V <= K, eta_max <= K, eta_min < eta_max).
    """
    return dataclasses.replace(
        mppi, num_samples=k, horizon=horizon or mppi.horizon,
        num_variants=min(mppi.num_variants, k),
        eta_max=min(mppi.eta_max, float(k)),
        eta_min=min(mppi.eta_min, float(k) / 2),
    )


def bench_agents(env_ids: Sequence[str], variants: Sequence[EngineVariant], ks: Sequence[int],
                 options: RunOptions, horizon: int | None = None,
                 report: IncrementalReport | None = None,
                 echo: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """One row per (task, variant, K), each added to ``report`` as soon as it is done."""
    rows = []
    for env_id in env_ids:
        for k in ks:
            for variant in variants:
                row = bench_agent(env_id, variant, k, options, horizon)
                rows.append(row)
                if report is not None:
                    report.add("agent", row)
                echo(agent_line(row))
    return rows


def bench_agent(env_id: str, variant: EngineVariant, k: int, options: RunOptions,
                horizon: int | None = None) -> dict[str, Any]:
    """Time ``act`` and the bare rollout of one agent; errors go into the row, not up.

    The variant's options apply over the task's own settings for that engine.

    Returns:
        ``env_id, engine, variant, K, T, substeps, V, settings, build_s, first_act_s, memory``,
        ``act_median_ms, act_p10_ms, act_p90_ms, act_min_ms, act_repeats``, the same with
        ``rollout_``, ``act_over_rollout`` and ``act_hz``; ``error`` and ``traceback`` instead
        when something failed.
    """
    row: dict[str, Any] = {"env_id": env_id, "engine": variant.engine, "variant": variant.label,
                           "K": k}
    agent = None
    env = None
    failure: Exception | None = None
    try:
        from mppi_gym.envs.builder import build_planner

        task = mppi_gym.make_task(env_id)
        config = agent_config(task.mppi, k, horizon)
        settings = variant.settings(task.planner.engine(variant.engine))
        row.update(T=config.horizon, substeps=task.substeps, V=config.num_variants,
                   settings=dataclasses.asdict(settings))
        with memory_probe(row):
            start = time.perf_counter()
            agent = build_planner(task, engine=variant.engine, engine_settings=settings,
                                  config=config)
            row["build_s"] = time.perf_counter() - start
            env = gym.make(env_id)
            obs, _ = env.reset(seed=options.seed)
            start = time.perf_counter()
            agent.act(obs)
            row["first_act_s"] = time.perf_counter() - start
            for _ in range(options.warmup):
                agent.act(obs)
        act_ms: list[float] = []
        for _ in range(options.repeats):
            start = time.perf_counter()
            action = agent.act(obs)
            act_ms.append(1e3 * (time.perf_counter() - start))
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs, _ = env.reset(seed=options.seed)
        parts = task.split_obs(obs)
        state = State(np.asarray(parts.qpos), np.asarray(parts.qvel))
        if agent.last is None:
            raise RuntimeError("MPPIAgent.act left no diagnostics (agent.last is None)")
        controls = as_engine_input(variant.engine, np.asarray(agent.last.controls))
        engine = agent.engine

        def bare_rollout() -> None:
            block(engine.rollout(state, controls))

        row.update(stats_ms(act_ms, prefix="act_"))
        rollout = timed(bare_rollout, options.repeats)
        row.update({f"rollout_{key}": value for key, value in rollout.items()})
        row["act_over_rollout"] = row["act_median_ms"] / row["rollout_median_ms"]
        row["act_hz"] = 1e3 / row["act_median_ms"]
    except Exception as err:  # one failing agent must not cost the other measurements
        failure = err
    finally:
        close_row(row, failure, agent, env)
    return row
