#!/usr/bin/env python
"""Episodes per minute when a planner plans E episodes in one engine call (``--batch-episodes``).

    python scripts/batch_episodes.py --env mppi_gym/PointNav-v0 --engine mujoco --sizes 1,4,8 \
        --episodes 16 --out benchmarks/scale/batch_episodes_point_nav_mujoco.json

For each E of ``--sizes``: a planner built with ``episodes=E`` runs the same seeds through
:func:`mppi_gym.evaluation.run_episodes_batched` (E worlds in lockstep, one engine call per
step); the wall time after two warm-up plans (JIT compilation of the update and of the
splice that gives a reset episode its fresh warm start), with the E worlds made before the
clock starts, gives episodes per minute and control steps per second. Every E's per-seed
results are compared with the first size's: on a deterministic engine (mujoco) they must be
the same episodes (the field ``same_results``; warp's runs differ in their last bits, so there
``successes`` per seed are what compares). The JSON carries the date, machine and
command (:mod:`mppi_gym.reports`).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

import numpy as np

from mppi_gym.envs.builder import build_planner, make_world
from mppi_gym.evaluation import run_episodes_batched, summarize
from mppi_gym.reports.report import output_path, write_report


def sizes(text: str) -> list[int]:
    values = [int(v) for v in text.split(",") if v.strip()]
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"--sizes must be a comma list of ints >= 1, got {text!r}")
    return values


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="mppi_gym/PointNav-v0")
    p.add_argument("--engine", default="mujoco")
    p.add_argument("--sizes", type=sizes, default=[1, 4, 8], help="the E to measure")
    p.add_argument("--episodes", type=int, default=16, help="episodes (seeds) per E")
    p.add_argument("--seed", type=int, default=0, help="the first episode's seed")
    p.add_argument("--samples", type=int, default=None, help="K per episode (task's default)")
    p.add_argument("--horizon", type=int, default=None, help="T (task's default)")
    p.add_argument("--max-steps", type=int, default=None, help="cut episodes to this length")
    p.add_argument("--out", type=output_path, required=True, help="the JSON report")
    args = p.parse_args(argv)
    env_kwargs = {} if args.max_steps is None else {"max_episode_steps": args.max_steps}
    seeds = list(range(args.seed, args.seed + args.episodes))
    rows, reference = [], None
    for e in args.sizes:
        world = make_world(args.env, env_kwargs=env_kwargs, seed=args.seed)
        task = getattr(world.unwrapped, "task")  # noqa: B009 - gymnasium types no task
        agent = build_planner(task, engine=args.engine, episodes=e,
                              num_samples=args.samples, horizon=args.horizon)
        first = world.reset(seed=args.seed)[0]
        # Compiles the update, then the splice of a fresh warm start into kept ones: neither
        # is part of the timing, and neither are the E worlds, made here.
        agent.act_batch(np.stack([first] * e))
        agent.reset(episode=0)
        agent.act_batch(np.stack([first] * e))
        agent.reset()
        worlds = [make_world(args.env, env_kwargs=env_kwargs, seed=args.seed) for _ in range(e)]
        start = time.perf_counter()
        results = run_episodes_batched(worlds.pop, agent, seeds)
        wall = time.perf_counter() - start
        outcome = [{k: v for k, v in r.summary().items() if not k.startswith("act_ms")}
                   for r in results]
        reference = outcome if reference is None else reference
        steps = sum(r.steps for r in results)
        summary = summarize(results)
        exact = agent.engine.deterministic  # warp's runs differ in their last bits
        rows.append({"episodes_per_call": e, "episodes": len(results), "steps": steps,
                     "wall_s": wall, "episodes_per_minute": 60.0 * len(results) / wall,
                     "steps_per_s": steps / wall, "success_rate": summary["success_rate"],
                     "act_ms_median": summary["act_ms"]["median"],
                     "successes": [r.is_success for r in results],
                     "same_results": outcome == reference, "deterministic_engine": exact})
        print(f"E {e:3d}: {rows[-1]['episodes_per_minute']:8.2f} episodes/min, "
              f"{rows[-1]['steps_per_s']:8.1f} steps/s, same results: "
              f"{rows[-1]['same_results']}", flush=True)
        config, engine_name = agent.config, agent.engine_name
        agent.close()
        world.close()
        # Rewritten after every size: a run cut short keeps the sizes it finished.
        write_report(args.out, {
            "env_id": args.env, "engine": engine_name, "env_kwargs": env_kwargs, "seeds": seeds,
            "num_samples": config.num_samples, "horizon": config.horizon, "rows": rows,
            "complete": e == args.sizes[-1]},
            "python " + shlex.join(["scripts/batch_episodes.py", *sys.argv[1:]]))
    print(f"wrote {args.out}", file=sys.stderr)
    same = all(r["same_results"] for r in rows if r["deterministic_engine"])
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
