#!/usr/bin/env python
"""Train Brax PPO on a task's MJX copy, then evaluate it in the Gymnasium world like MPPI.

    python scripts/train_brax.py mppi_gym/PointNav-v0 --timesteps 2000000 \\
        --model runs/brax_point_nav.npz --json benchmarks/cpu/brax_ppo_point_nav.json

`--model` saves the policy for `mppi-gym eval ID --agent brax:PATH`.

Training runs on JAX's default device (the GPU where there is one; on a CPU only small models
are practical). The evaluation is `mppi_gym.evaluation.run_episodes` with seeds 0..N-1, the loop
`mppi-gym run` uses for MPPI, so the JSON reports compare line by line; the training layouts come
from seeds 1_000_000 and up (see `mppi_gym.agents.brax_ppo`).
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import time
from typing import Any

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.brax_ppo import PPOConfig, TaskBraxEnv, save_policy, train_ppo
from mppi_gym.bench.report import write_report
from mppi_gym.evaluation import results_record, run_episodes


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("id")
    p.add_argument("--timesteps", type=int, default=PPOConfig.num_timesteps)
    p.add_argument("--num-envs", type=int, default=PPOConfig.num_envs)
    p.add_argument("--reward-scaling", type=float, default=PPOConfig.reward_scaling)
    p.add_argument("--entropy-cost", type=float, default=PPOConfig.entropy_cost)
    p.add_argument("--learning-rate", type=float, default=PPOConfig.learning_rate)
    p.add_argument("--layouts", type=int, default=256, help="training episode starts")
    p.add_argument("--seed", type=int, default=0, help="training seed; evaluation uses 0..N-1")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    p.add_argument("--model", default=None, help="save the trained policy here (.npz)")
    p.add_argument("--json", default=None, help="write the evaluation report here")
    args = p.parse_args(argv)

    config = PPOConfig(num_timesteps=args.timesteps, num_envs=args.num_envs,
                       batch_size=args.num_envs, reward_scaling=args.reward_scaling,
                       entropy_cost=args.entropy_cost, learning_rate=args.learning_rate)
    env = TaskBraxEnv(args.id, layouts=args.layouts)
    progress: list[dict[str, Any]] = []

    def log(step: int, metrics: Any) -> None:
        row = {"step": int(step), **{k: float(v) for k, v in metrics.items()}}
        progress.append(row)
        reward = row.get("eval/episode_reward", float("nan"))
        print(f"step {step}: eval episode reward {reward:.1f}", flush=True)

    start = time.perf_counter()
    policy, metrics = train_ppo(env, config, seed=args.seed, progress=log)
    train_s = time.perf_counter() - start
    if args.model:
        save_policy(policy, args.model)
    results = run_episodes(args.id, policy, args.episodes, seed=0)
    record = results_record(
        args.id, results, policy="brax PPO (MJX)", config=dataclasses.asdict(config),
        layouts=args.layouts, train_seed=args.seed, train_s=train_s, progress=progress,
        final_metrics=metrics)
    summary = record["summary"]
    print(f"{args.id} Brax PPO after {args.timesteps} steps ({train_s:.0f} s): "
          f"{summary['successes']}/{summary['episodes']} successes")
    if args.json:
        write_report(args.json, record,
                     "python scripts/train_brax.py " + " ".join(shlex.quote(a) for a in argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
