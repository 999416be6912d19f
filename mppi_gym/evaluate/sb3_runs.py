"""What ``scripts/train_sb3.py`` runs: one training run with its report, or a sweep over
training seeds, one after another or as Ray tasks.

:func:`train_and_report` trains one :class:`SB3Run` (:func:`mppi_gym.agents.sb3_training.train`),
plots its curve, evaluates ``model.zip`` and ``last.zip`` on seeds 0..N-1 through the one loop
and writes ``report.json`` (the budget: steps, wall and CPU time, and the machine that trained
it). :func:`sweep_seeds` does that once per training seed into ``OUT/seed<N>/`` and keeps
``OUT/sweep.json``: every seed's result (success rate and return of ``model.zip``, its budget
and host) with their mean and spread over the seeds. With :class:`ClusterOptions` each seed is
one Ray task (:func:`mppi_gym.cluster.tasks.run_calls`) holding ``cores`` CPUs, which are also
the run's torch threads; with one thread a seed's run is the same with or without Ray. A seed
that fails is recorded with its error and the other seeds run on.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import socket
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SWEEP_FILE", "SB3Run", "run_seed", "seed_list", "spread", "sweep_seeds",
           "train_and_report"]

SWEEP_FILE = "sweep.json"


@dataclasses.dataclass(frozen=True)
class SB3Run:
    """One training run's settings, as ``train_sb3.py`` takes them; picklable (it travels to a
    Ray worker). Fields are :func:`~mppi_gym.agents.sb3_training.train`'s arguments of the
    same names; ``episodes`` is the final evaluation's (seeds 0..N-1)."""

    env_id: str
    algo: str = "SAC"
    reward: str = "shaped"
    timesteps: int = 100_000
    seed: int = 0
    entry: str | None = None
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    eval_every: int = 10_000
    eval_episodes: int = 20
    episodes: int = 100
    shaping_gamma: float | None = None
    reward_weights: Mapping[str, float] | None = None
    env_options: Mapping[str, Any] | None = None
    features: str | None = None
    n_envs: int = 1
    wall_limit_s: float | None = None
    resume: str | None = None
    threads: int = 1

    def __post_init__(self) -> None:
        for name in ("timesteps", "eval_every", "eval_episodes", "episodes", "n_envs",
                     "threads"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an int >= 0, got {self.seed!r}")


def seed_list(text: str) -> list[int]:
    """An argparse type: training seeds such as ``0,1,2``, ``0-4`` or ``0-2,7`` (each >= 0,
    none twice), in the order given."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            first, sep, last = part.strip().partition("-")
            low, high = int(first), int(last) if sep else int(first)
            if low < 0 or high < low:
                raise ValueError
            seeds.extend(range(low, high + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected seeds like 0,1,2 or 0-4 (each >= 0, ranges low-high), got {text!r}"
        ) from None
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise argparse.ArgumentTypeError(f"seeds {twice} appear twice in {text!r}")
    return seeds


def train_and_report(run: SB3Run, out: str | Path, command: str,
                     progress: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """Train ``run`` into ``out`` (checkpoints, ``curve.png``), evaluate ``model.zip`` and
    ``last.zip`` on seeds 0..``run.episodes``-1 and write ``out/report.json``; returns the
    run's row of a sweep (:func:`_row`)."""
    import gymnasium as gym

    import mppi_gym  # noqa: F401 - registers the ids (on a Ray worker too)
    from mppi_gym.agents.sb3_training import plot_curve, train
    from mppi_gym.evaluate.loading import load_agent, parse_agent_spec
    from mppi_gym.evaluation import results_record, run_episodes, summarize
    from mppi_gym.reports.provenance import package_versions
    from mppi_gym.reports.report import write_report

    folder = Path(out)
    trained = train(run.env_id, run.algo, run.reward, run.timesteps, folder, seed=run.seed,
                    entry=run.entry, overrides=dict(run.overrides), eval_every=run.eval_every,
                    eval_episodes=run.eval_episodes, shaping_gamma=run.shaping_gamma,
                    reward_weights=dict(run.reward_weights or {}) or None,
                    env_options=dict(run.env_options or {}) or None, features=run.features,
                    n_envs=run.n_envs, wall_limit_s=run.wall_limit_s, resume=run.resume,
                    progress=progress, threads=run.threads)
    label = f"{run.algo} {trained.entry.split(':')[1]}, reward={run.reward}" + (
        f", features={run.features}" if run.features else "")
    plot_curve({label: trained}, folder / "curve.png", title=f"{run.env_id}: {label}")
    env = gym.make(run.env_id, **trained.env_kwargs)
    agents = {name: load_agent(parse_agent_spec(f"sb3:{folder / name}.zip"), env)
              for name in ("model", "last")}
    results = {name: run_episodes(env, agent.policy, run.episodes, seed=0)
               for name, agent in agents.items()}
    env.close()
    record = results_record(
        run.env_id, results["model"], policy=f"stable-baselines3 {run.algo}",
        agent=agents["model"].settings, reward=run.reward, training=trained.record(),
        host=socket.gethostname(),
        last_checkpoint={"agent": agents["last"].settings,
                         "summary": summarize(results["last"])},
        rl_versions=package_versions(("stable-baselines3", "sb3-contrib", "torch")))
    write_report(folder / "report.json", record, command)
    return _row(run.seed, folder, record, results)


def _row(seed: int, folder: Path, record: Mapping[str, Any],
         results: Mapping[str, Sequence[Any]]) -> dict[str, Any]:
    """A finished seed in ``sweep.json``: its folder, the result of ``model.zip`` (and of
    ``last.zip``) on the evaluation seeds, and its budget."""
    def mean_return(res: Sequence[Any]) -> float:
        return float(np.mean([r.episode_return for r in res])) if res else math.nan

    training = record["training"]
    return {"seed": seed, "ok": True, "folder": folder.name,
            "success_rate": record["summary"]["success_rate"],
            "successes": record["summary"]["successes"],
            "episodes": record["summary"]["episodes"],
            "mean_return": mean_return(results["model"]),
            "last_success_rate": float(np.mean([r.is_success for r in results["last"]])),
            "last_mean_return": mean_return(results["last"]),
            "trained_steps": training["trained_steps"], "wall_s": training["wall_s"],
            "cpu_s": training["cpu_s"], "threads": training["threads"],
            "host": record["host"]}


def run_seed(run: SB3Run, out: str, command: str,
             progress: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """:func:`train_and_report` of one seed as a sweep row that never raises for the run's
    own failure: the row then says ``ok: false`` with the error and its traceback. A Ray
    task's function (module level, so that Ray sends it by name)."""
    began = time.perf_counter()
    try:
        return train_and_report(run, out, command, progress=progress)
    except Exception as err:
        return {"seed": run.seed, "ok": False, "folder": Path(out).name,
                "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(),
                "wall_s": time.perf_counter() - began, "host": socket.gethostname()}


def spread(values: Sequence[float]) -> dict[str, float | int]:
    """Mean, standard deviation (over the seeds, not a sample estimate), min and max."""
    a = np.asarray(values, dtype=float)
    if not a.size:
        return {"count": 0, "mean": math.nan, "std": math.nan, "min": math.nan,
                "max": math.nan}
    return {"count": int(a.size), "mean": float(a.mean()), "std": float(a.std()),
            "min": float(a.min()), "max": float(a.max())}


def sweep_seeds(run: SB3Run, seeds: Sequence[int], out: str | Path, command: str,
                cluster: Any = None,
                echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Train ``run`` once per seed of ``seeds`` into ``out/seed<N>/`` and write
    ``out/sweep.json`` after every seed that ends; returns that document's payload.

    Args:
        cluster: a connected :class:`~mppi_gym.cluster.ray_backend.Cluster` (the caller's
            ``with``): every seed is one Ray task of ``cluster.options.cores`` CPUs, which
            are the run's torch threads. None: the seeds one after another here, on
            ``run.threads`` threads.
        echo: gets a line per seed that ends (and the curve points of a run here).
    """
    from mppi_gym.reports.report import write_report

    if not seeds:
        raise ValueError("seeds: give at least one training seed")
    folder = Path(out)
    if cluster is not None:
        run = dataclasses.replace(run, threads=cluster.options.cores)
    rows: dict[int, dict[str, Any]] = {}
    doc: dict[str, Any] = {}

    def done(seed: int, row: dict[str, Any]) -> None:
        rows[seed] = row
        echo(f"seed {seed}: " + (
            f"{row['successes']}/{row['episodes']} successes, return {row['mean_return']:.2f} "
            f"({row['trained_steps']} steps, {row['wall_s']:.0f} s on {row['host']})"
            if row["ok"] else f"FAILED: {row['error']}"))
        doc.clear()
        doc.update(_sweep_doc(run, seeds, rows, cluster))
        write_report(folder / SWEEP_FILE, doc, command)

    calls = [(dataclasses.replace(run, seed=s), str(folder / f"seed{s}"), command)
             for s in seeds]
    if cluster is None:
        for call in calls:
            seed = call[0].seed

            def show(point: Any, seed: int = seed) -> None:
                echo(f"seed {seed}: {point.steps:>8} steps {point.wall_s:7.0f} s: success "
                     f"{point.success_rate:.0%}, return {point.mean_return:8.2f}")

            done(seed, run_seed(*call, progress=show))
    else:
        from mppi_gym.cluster.tasks import run_calls

        def on_done(i: int, result: Any, error: BaseException | None) -> None:
            seed = seeds[i]
            done(seed, result if error is None else {
                "seed": seed, "ok": False, "folder": f"seed{seed}",
                "error": f"{type(error).__name__}: {error}".splitlines()[0],
                "host": None})

        run_calls(cluster, run_seed, calls, on_done)
    return doc


def _sweep_doc(run: SB3Run, seeds: Sequence[int], rows: Mapping[int, Mapping[str, Any]],
               cluster: Any) -> dict[str, Any]:
    """``sweep.json``'s payload: the settings, every seed's row in seed order (those still
    running missing), and the mean and spread over the seeds that finished."""
    ok = [rows[s] for s in seeds if s in rows and rows[s]["ok"]]
    settings = {k: v for k, v in dataclasses.asdict(run).items() if k != "seed"}
    return {"env_id": run.env_id, "algo": run.algo, "settings": settings,
            "seeds": list(seeds), "complete": len(rows) == len(seeds),
            "failed": [s for s in seeds if s in rows and not rows[s]["ok"]],
            "cluster": cluster.describe() if cluster is not None else None,
            "runs": [rows[s] for s in seeds if s in rows],
            "success_rate": spread([r["success_rate"] for r in ok]),
            "mean_return": spread([r["mean_return"] for r in ok]),
            "last_success_rate": spread([r["last_success_rate"] for r in ok])}
