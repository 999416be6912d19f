"""Making a row's run: the one evaluation loop on the row's world, a report after every episode.

:func:`run_row` runs MPPI (or, for the fabrics rows, :class:`~mppi_gym.agents.fabrics.
FabricsAgent`) with a row's :class:`~mppi_gym.paper.runs.RunSettings` through
:func:`mppi_gym.evaluation.run_episodes`, and writes what ``mppi-gym run --json`` writes (or
``scripts/fabrics_eval.py`` for fabrics) plus the ``paper_row`` block, rewritten after every
episode: a run that is stopped keeps its episodes, marked incomplete, and is made again from
its first episode next time.

With a :class:`~mppi_gym.cluster.ray_backend.Cluster`, an MPPI row's episodes run on its
workers (each builds the row's world and planner once, from a :class:`RowWorkload`) and come
back in seed order into the same report; an episode's result does not depend on which worker
ran it or after which episodes (the planner's noise is drawn once from its seed and ``reset``
clears the warm start), so the run is the sequential one. The fabrics rows run here, where
their environment is.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mppi_gym.paper.runs import FABRICS_POLICY, RunSettings, git_commit, run_path
from mppi_gym.reports.provenance import now_utc
from mppi_gym.reports.report import IncrementalReport

__all__ = ["RowWorkload", "fabrics_available", "run_row"]


def fabrics_available() -> str | None:
    """None when the fabrics environment is there, else why not (and how to make it)."""
    from mppi_gym.agents.fabrics import FabricsUnavailable, fabrics_python

    try:
        fabrics_python()
    except FabricsUnavailable as err:
        return str(err)
    return None


def _solver_ms(agent: Any) -> dict[str, float] | None:
    solve = np.asarray(getattr(agent, "solve_times_s", []), dtype=float) * 1e3
    if not solve.size:
        return None
    return {"median": float(np.median(solve)), "p95": float(np.percentile(solve, 95)),
            "mean": float(solve.mean()), "count": int(solve.size)}


def _build(s: RunSettings, engine_options: Sequence[str] = ()
           ) -> tuple[Any, Any, dict[str, Any]]:
    """The world, the agent and the record's fields before the first episode
    (``engine_options``: ``KEY=VALUE`` over the MPPI engine's settings, e.g. its threads)."""
    import gymnasium as gym

    import mppi_gym  # noqa: F401 - registers the ids
    from mppi_gym.evaluation import results_record, run_record

    env = gym.make(s.env_id, **s.env_kwargs)
    task = env.unwrapped.task  # type: ignore[attr-defined]
    try:
        if s.agent == "fabrics":
            from mppi_gym.agents.fabrics import FabricsAgent

            agent: Any = FabricsAgent(task)
            cap = env.spec.max_episode_steps if env.spec is not None else None
            fields = results_record(s.env_id, [], policy=FABRICS_POLICY,
                                    env_kwargs=dict(s.env_kwargs), max_episode_steps=cap,
                                    fabrics=agent.settings, solver_ms=None)
        else:
            from mppi_gym.envs.builder import build_planner

            agent = build_planner(task, engine=s.engine, num_samples=s.samples,
                                  horizon=s.horizon, seed=s.seed,
                                  engine_options=engine_options)
            fields = run_record(s.env_id, dict(s.env_kwargs), agent, [])
    except BaseException:
        env.close()
        raise
    return env, agent, fields


@dataclasses.dataclass(frozen=True)
class RowWorkload:
    """What a cluster worker builds for an MPPI row: its world and planner (one agent), the
    mujoco engine on the worker's cores; no recorder."""

    settings: RunSettings

    @property
    def key(self) -> str:
        return json.dumps(self.settings.as_dict(), sort_keys=True)

    def build(self, cores: int) -> tuple[Any, list[Any]]:
        threads = (f"nthread={cores}",) if self.settings.engine == "mujoco" else ()
        env, agent, _ = _build(self.settings, threads)
        return env, [agent]

    def recorder(self, episode: Any) -> None:
        return None


def run_row(s: RunSettings, out: Path, command: str,
            echo: Callable[[str], None] = print, cluster: Any = None) -> Path:
    """Make ``s``'s run under ``out`` (``runs/<file>``), one report after every episode;
    an MPPI row's episodes on ``cluster``'s workers where one is given.

    Raises whatever stopped the run (KeyboardInterrupt included) after marking the report
    incomplete with the reason.
    """
    from mppi_gym.evaluation import summarize

    path = run_path(out, s)
    env, agent, fields = _build(s)
    if s.agent == "fabrics":
        cluster = None  # its planner process runs in the fabrics environment, here
    if cluster is not None:
        fields["cluster"] = cluster.describe()
    source = {"kind": "run", "commit": git_commit(), "started": now_utc()}
    paper_row = {"key": s.row, "settings": s.as_dict(), "source": source}
    report = IncrementalReport(path, {"complete": False, "stopped": None, **fields,
                                      "paper_row": paper_row}, command)
    results: list[Any] = []

    def progress(i: int, result: Any) -> None:
        results.append(result)
        extra = {"solver_ms": _solver_ms(agent)} if s.agent == "fabrics" else {}
        report.add("episodes", result.summary(), summary=summarize(results), **extra)
        echo(f"  {s.row} {s.engine}: episode {i + 1}/{s.episodes} (seed {result.seed}) "
             f"{'success' if result.is_success else 'failure'} after {result.steps} steps")

    from mppi_gym.evaluation import run_episodes

    try:
        if cluster is None:
            run_episodes(env, agent, s.episodes, s.seed, progress=progress)
        else:
            from mppi_gym.cluster.ray_backend import Episode

            agent.close()  # built here for the record's fields: the workers plan
            cluster.sweep(RowWorkload(s), [Episode(0, i, s.seed + i) for i in range(s.episodes)],
                          lambda done: progress(done.episode.index, done.result))
    except BaseException as err:
        if cluster is not None:
            report.doc["cluster"] = cluster.describe()  # the workers replaced so far
        report.update(stopped=f"{type(err).__name__}: {err}")
        raise
    finally:
        close = getattr(agent, "close", None)
        if close is not None:
            close()
        env.close()
    report.update(complete=True, **({"cluster": cluster.describe()} if cluster else {}))
    return path
