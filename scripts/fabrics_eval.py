#!/usr/bin/env python
"""Evaluate the optimization-fabrics baseline on PointNav or PandaReach, like MPPI.

    bash scripts/fabrics_env.sh      # once: the fabrics environment (.venv-fabrics)
    python scripts/fabrics_eval.py mppi_gym/PointNav-v0 --episodes 100 \\
        --json benchmarks/fabrics/point_nav.json

The loop is `mppi_gym.evaluation.run_episodes` with seeds SEED..SEED+N-1 on the registered id,
the one `mppi-gym run` uses for MPPI, so the worlds, seeds and metrics are MPPI's.
`--max-episode-steps` lengthens the episode (the registered cap otherwise). The report adds the
planner's own solve time per act (`solver_ms`, inside the fabrics process) to the act time of
the loop (`summary.act_ms`, the round trip through the process included).
"""

from __future__ import annotations

import argparse
import shlex
import sys

import gymnasium as gym
import numpy as np

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.fabrics import FabricsAgent
from mppi_gym.evaluation import EpisodeResult, results_record, run_episodes
from mppi_gym.reports.report import check_output_path, write_report


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("id", choices=["mppi_gym/PointNav-v0", "mppi_gym/PandaReach-v0"])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--max-episode-steps", type=int, default=None,
                   help="episode cap in control steps (default: the id's own)")
    p.add_argument("--json", default=None, help="write the report here")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.seed < 0:
        p.error("--episodes must be >= 1 and --seed >= 0")
    if args.json:
        try:
            check_output_path(args.json)
        except ValueError as err:
            p.error(str(err))

    env_kwargs = {} if args.max_episode_steps is None else {
        "max_episode_steps": args.max_episode_steps}
    env = gym.make(args.id, **env_kwargs)
    agent = FabricsAgent(env.unwrapped.task)  # type: ignore[attr-defined]
    cap = env.spec.max_episode_steps if env.spec is not None else None

    def progress(i: int, r: EpisodeResult) -> None:
        print(f"episode {i + 1}/{args.episodes}: seed {r.seed}, {r.steps} steps, success "
              f"{r.is_success}, contacts {r.metrics.get('contact_count')}", file=sys.stderr)

    try:
        results = run_episodes(env, agent, args.episodes, seed=args.seed, progress=progress)
    finally:
        agent.close()
        env.close()
    solve = np.asarray(agent.solve_times_s) * 1e3
    record = results_record(
        args.id, results, policy="optimization fabrics", env_kwargs=env_kwargs,
        max_episode_steps=cap, fabrics=agent.settings,
        solver_ms={"median": float(np.median(solve)), "p95": float(np.percentile(solve, 95)),
                   "mean": float(solve.mean()), "count": int(solve.size)})
    s = record["summary"]
    m = s["metrics"]
    ttg = m.get("time_to_goal", {"mean": float("nan"), "std": float("nan")})
    print(f"{args.id} fabrics, seeds {args.seed}-{args.seed + args.episodes - 1}, cap {cap}: "
          f"{s['successes']}/{s['episodes']} successes, time to goal {ttg['mean']:.2f} +- "
          f"{ttg['std']:.2f} s, contacts {m['contact_count']['mean']:.2f}, solver "
          f"{record['solver_ms']['median']:.2f} ms, act {s['act_ms']['median']:.2f} ms")
    if args.json:
        write_report(args.json, record,
                     "python scripts/fabrics_eval.py " + " ".join(shlex.quote(a) for a in argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
