#!/usr/bin/env python
"""Train a stable-baselines3 baseline on a registered task, then evaluate it like MPPI.

    python scripts/train_sb3.py mppi_gym/PointNav-v0 --algo PPO --timesteps 200000 \\
        --model runs/ppo_point_nav --json benchmarks/cpu/ppo_point_nav.json

The evaluation is `mppi_gym.evaluation.run_episodes` with seeds 0..N-1, the loop that
`mppi-gym run` uses for MPPI, so the two JSON reports compare line by line.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time

import gymnasium as gym

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.baselines import ALGORITHMS, SB3Policy, algorithm
from mppi_gym.bench.report import write_report
from mppi_gym.evaluation import results_record, run_episodes


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("id")
    p.add_argument("--algo", default="PPO", choices=ALGORITHMS)
    p.add_argument("--timesteps", type=int, default=200_000)
    p.add_argument("--seed", type=int, default=0, help="training seed; evaluation uses 0..N-1")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    p.add_argument("--model", default=None, help="save the trained model here")
    p.add_argument("--json", default=None, help="write the evaluation report here")
    args = p.parse_args(argv)
    if args.timesteps < 1:
        p.error(f"--timesteps must be >= 1, got {args.timesteps}")

    env = gym.make(args.id)
    model = algorithm(args.algo)("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    train_s = time.perf_counter() - start
    env.close()
    if args.model:
        model.save(args.model)
    policy = SB3Policy(model)
    results = run_episodes(args.id, policy, args.episodes, seed=0)
    record = results_record(args.id, results, policy=f"stable-baselines3 {args.algo}",
                            timesteps=args.timesteps, train_seed=args.seed, train_s=train_s)
    summary = record["summary"]
    print(f"{args.id} {args.algo} after {args.timesteps} steps ({train_s:.0f} s): "
          f"{summary['successes']}/{summary['episodes']} successes")
    if args.json:
        write_report(args.json, record,
                     "python scripts/train_sb3.py " + " ".join(shlex.quote(a) for a in argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
