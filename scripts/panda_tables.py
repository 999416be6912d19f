#!/usr/bin/env python
"""The Panda tables of the paper (experiments 2, 4, 5) with one engine and one K, as JSON.

    python scripts/panda_tables.py --engine warp --samples 500 --out benchmarks/h100 push reach
    python scripts/panda_tables.py --engine mujoco --out benchmarks/cpu objects

Each table is the task defaults except the engine and K (no ``--samples``: each task's own K),
seeds 0, 1, ... as ``mppi-gym run --seed 0`` would use them:

- ``push``: PandaPush-v0, 20 episodes to each of Pose 1 and Pose 2;
- ``reach``: PandaReach-v0, 100 episodes;
- ``objects``: PandaPushObjects-v0, 10 episodes x 3 goals for each object A-E.

One agent serves every run of a table that shares a planner model (both poses; the three goals
of an object), so the engine is built (and, on a GPU, captured) once per model. Each table
lands in one file ``OUT/<table>_<engine>_k<K>.json``: the date, machine and command, and per run
what ``mppi-gym run --json`` writes (summary and every episode).
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mppi_gym.agents import MPPIAgent
from mppi_gym.engines import resolve_engine
from mppi_gym.envs import make_task
from mppi_gym.evaluation import run_episodes, run_record
from mppi_gym.reports.report import write_report

# table -> (env id, episodes per run, [(task kwargs, [env kwargs of each run sharing it])])
TABLES: dict[str, tuple[str, int, list[tuple[dict[str, Any], list[dict[str, Any]]]]]] = {
    "push": ("mppi_gym/PandaPush-v0", 20, [({}, [{"goal_pose": 1}, {"goal_pose": 2}])]),
    "reach": ("mppi_gym/PandaReach-v0", 100, [({}, [{}])]),
    "objects": ("mppi_gym/PandaPushObjects-v0", 10, [
        ({"object": obj}, [{"object": obj, "goal": goal} for goal in range(3)])
        for obj in "ABCDE"]),
}


def run_table(name: str, engine: str, samples: int | None, seed: int,
              episodes: int | None = None,
              save: Callable[[list[dict[str, Any]]], None] | None = None) -> list[dict[str, Any]]:
    """Every run of table ``name``; ``save(runs)`` after each run, so a crash keeps them."""
    env_id, default_episodes, groups = TABLES[name]
    episodes = episodes or default_episodes
    runs = []
    for task_kwargs, run_kwargs in groups:
        task = make_task(env_id, **task_kwargs)
        config = task.mppi if samples is None else dataclasses.replace(task.mppi,
                                                                       num_samples=samples)
        config = dataclasses.replace(config, seed=seed)
        agent = MPPIAgent(task, config, engine=engine)
        try:
            for env_kwargs in run_kwargs:
                start = time.perf_counter()
                results = run_episodes(env_id, agent, episodes, seed, env_kwargs=env_kwargs)
                runs.append({**run_record(env_id, env_kwargs, agent, results),
                             "wall_s": round(time.perf_counter() - start, 1)})
                summary = runs[-1]["summary"]
                if save is not None:
                    save(runs)
                print(f"{name} {env_kwargs}: {summary['successes']}/{summary['episodes']} "
                      f"successes, act median {summary['act_ms']['median']:.2f} ms", flush=True)
        finally:
            agent.close()
    return runs


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("tables", nargs="+", choices=sorted(TABLES))
    p.add_argument("--engine", default="auto")
    p.add_argument("--samples", type=int, default=None, help="K (default: each task's own)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per run (default: the table's own; fewer for a smoke test)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    command = shlex.join(["python", "scripts/panda_tables.py", *(argv or sys.argv[1:])])
    for name in args.tables:
        k = "default" if args.samples is None else args.samples
        path = args.out / f"{name}_{resolve_engine(args.engine)}_k{k}.json"

        def save(runs: list[dict[str, Any]], name: str = name, path: Path = path) -> None:
            write_report(str(path), {"table": name, "runs": runs}, command)

        run_table(name, args.engine, args.samples, args.seed, args.episodes, save)
        print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
