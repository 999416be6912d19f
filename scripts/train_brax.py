#!/usr/bin/env python
"""Train Brax PPO on a task's MJX copy, then evaluate it in the Gymnasium world like MPPI.

    python scripts/train_brax.py mppi_gym/PointNav-v0 --reward shaped --features point_nav \\
        --timesteps 20000000 --num-envs 2048 --batch-size 512 --num-minibatches 32 \\
        --model runs/brax_point_nav.npz --json runs/brax_ppo_point_nav.json

`--model` saves the policy for `mppi-gym eval ID --agent brax:PATH` (its header names the
reward and the feature map, which the evaluation rebuilds for the world's task).

`--reward shaped` trains on the task's shaped reward (`gym.make(id, reward="shaped")`, the one
the SB3 baselines train on) with the potential's discount `--shaping-gamma` (default: PPO's
`--discounting`, which keeps the shaping policy-invariant, as SB3's training does);
`--features NAME` gives the policy the feature map of `mppi_gym.agents.sb3_features`.

Training runs on every local device of JAX's default backend (all GPUs of the machine, Brax's
own `pmap` over them; on a CPU only small models are practical); `--devices N` takes the first
N. `--num-envs` and `--batch-size` must be multiples of the device count: another value is
refused naming both numbers (not rounded, so the report's settings are those that trained).
`--max-wall-s` ends training at the first Brax evaluation after which another stretch between
evaluations like the last would pass that many seconds since the start (compilation included),
and keeps the policy evaluated there. The evaluation is `mppi_gym.evaluation.run_episodes` with
seeds 0..N-1, the loop `mppi-gym run` uses for MPPI, so the JSON reports compare line by line;
the training layouts come from seeds 1_000_000 and up (see `mppi_gym.agents.brax_ppo`). The
report also holds the training budget (steps, wall time, steps/s, the count, kinds and names of
the devices it trained on) and the learning curve: Brax's evaluation metrics at every progress
call (`eval/episode_reward`, `eval/episode_success` = the success rate, ...), with the wall
time of each.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import time
from typing import Any

import jax

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents import brax_ppo
from mppi_gym.agents.brax_ppo import REWARDS, PPOConfig, TaskBraxEnv, save_policy, train_ppo
from mppi_gym.agents.sb3_features import FEATURE_MAPS
from mppi_gym.evaluate.brax_training import (
    layer_sizes,
    shaped_reward_weights,
    steps_per_s_after_compile,
    weight_item,
)
from mppi_gym.evaluation import results_record, run_episodes
from mppi_gym.reports.report import write_report


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    d = PPOConfig()
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("id")
    p.add_argument("--reward", choices=REWARDS, default="cost",
                   help="cost: -cost, the planner's; shaped: the task's reward for RL")
    p.add_argument("--features", choices=sorted(FEATURE_MAPS), default=None,
                   help="the policy's feature map (default: the raw observation)")
    p.add_argument("--shaping-gamma", type=float, default=None,
                   help="the shaped reward's potential discount (default: --discounting)")
    p.add_argument("--reward-weight", type=weight_item, action="append", default=[],
                   metavar="KEY=VALUE", help="a shaped-reward weight over the task's, e.g. "
                   "contact=10 (repeatable), as train_sb3.py takes it")
    p.add_argument("--timesteps", type=int, default=d.num_timesteps)
    p.add_argument("--num-envs", type=int, default=d.num_envs)
    p.add_argument("--batch-size", type=int, default=None, help="default: --num-envs")
    p.add_argument("--num-minibatches", type=int, default=d.num_minibatches)
    p.add_argument("--unroll-length", type=int, default=d.unroll_length)
    p.add_argument("--num-updates-per-batch", type=int, default=d.num_updates_per_batch)
    p.add_argument("--learning-rate", type=float, default=d.learning_rate)
    p.add_argument("--entropy-cost", type=float, default=d.entropy_cost)
    p.add_argument("--discounting", type=float, default=d.discounting)
    p.add_argument("--reward-scaling", type=float, default=d.reward_scaling)
    p.add_argument("--clipping-epsilon", type=float, default=d.clipping_epsilon)
    p.add_argument("--gae-lambda", type=float, default=d.gae_lambda)
    p.add_argument("--max-grad-norm", type=float, default=d.max_grad_norm,
                   help="gradient clipping (default: none)")
    p.add_argument("--no-normalize-observations", action="store_true",
                   help="feed the policy unnormalised inputs")
    p.add_argument("--policy-layers", type=layer_sizes, default=d.policy_hidden_layer_sizes,
                   help="policy hidden layers, e.g. 64,64")
    p.add_argument("--value-layers", type=layer_sizes, default=d.value_hidden_layer_sizes,
                   help="value hidden layers, e.g. 128,128")
    p.add_argument("--num-evals", type=int, default=d.num_evals,
                   help="Brax evaluations (learning-curve points, the first at step 0)")
    p.add_argument("--num-eval-envs", type=int, default=d.num_eval_envs)
    p.add_argument("--num-resets-per-eval", type=int, default=d.num_resets_per_eval,
                   help="re-draw every env's start this often between evaluations")
    p.add_argument("--max-wall-s", type=float, default=None,
                   help="wall budget [s] of setup and training (see above)")
    p.add_argument("--layouts", type=int, default=256, help="training episode starts")
    p.add_argument("--devices", type=int, default=None, metavar="N",
                   help="train on the first N local devices (default: all, e.g. every GPU)")
    p.add_argument("--seed", type=int, default=0, help="training seed; evaluation uses 0..N-1")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    p.add_argument("--model", default=None, help="save the trained policy here (.npz)")
    p.add_argument("--json", default=None, help="write the evaluation report here")
    args = p.parse_args(argv)

    try:
        config = PPOConfig(
            num_timesteps=args.timesteps, num_envs=args.num_envs,
            batch_size=args.batch_size or args.num_envs, num_minibatches=args.num_minibatches,
            unroll_length=args.unroll_length, num_updates_per_batch=args.num_updates_per_batch,
            learning_rate=args.learning_rate, entropy_cost=args.entropy_cost,
            discounting=args.discounting, reward_scaling=args.reward_scaling,
            clipping_epsilon=args.clipping_epsilon, gae_lambda=args.gae_lambda,
            max_grad_norm=args.max_grad_norm,
            normalize_observations=not args.no_normalize_observations,
            policy_hidden_layer_sizes=args.policy_layers,
            value_hidden_layer_sizes=args.value_layers, num_evals=args.num_evals,
            num_eval_envs=args.num_eval_envs, num_resets_per_eval=args.num_resets_per_eval)
        devices = brax_ppo.training_devices(args.devices)
        brax_ppo.check_devices(config, len(devices))
    except ValueError as err:
        p.error(str(err))
    weights = None
    shaping_gamma = args.shaping_gamma if args.shaping_gamma is not None else args.discounting
    overrides = dict(args.reward_weight)
    if overrides and args.reward != "shaped":
        p.error(f"--reward-weight {overrides} needs --reward shaped")
    if args.reward == "shaped":
        try:
            weights = shaped_reward_weights(args.id, overrides, shaping_gamma)
        except ValueError as err:
            p.error(str(err))
    start = time.perf_counter()
    env = TaskBraxEnv(args.id, layouts=args.layouts, reward=args.reward,
                      reward_weights=weights, features=args.features)
    setup_s = time.perf_counter() - start
    progress: list[dict[str, Any]] = []

    def log(step: int, metrics: Any) -> None:
        row = {"step": int(step), "wall_s": time.perf_counter() - start,
               **{k: float(v) for k, v in metrics.items()}}
        progress.append(row)
        reward = row.get("eval/episode_reward", float("nan"))
        success = row.get("eval/episode_success", float("nan"))
        print(f"step {step} ({row['wall_s']:.0f} s): eval episode reward {reward:.2f}, "
              f"success {success:.2f}", flush=True)

    policy, metrics = train_ppo(env, config, seed=args.seed, progress=log,
                                max_wall_s=(None if args.max_wall_s is None
                                            else max(args.max_wall_s - setup_s, 0.0)),
                                devices=len(devices))
    train_s = time.perf_counter() - start - setup_s
    steps = int(metrics["training/env_steps"])
    if args.model:
        save_policy(policy, args.model)
    eval_start = time.perf_counter()
    results = run_episodes(args.id, policy, args.episodes, seed=0)
    eval_s = time.perf_counter() - eval_start
    record = results_record(
        args.id, results, policy="brax PPO (MJX)", config=dataclasses.asdict(config),
        reward=args.reward, features=args.features,
        reward_weights=dataclasses.asdict(weights) if weights is not None else None,
        shaping_gamma=shaping_gamma if args.reward == "shaped" else None,
        layouts=args.layouts, train_seed=args.seed,
        **brax_ppo.device_record(devices), backend=jax.default_backend(),
        train_steps=steps, setup_s=setup_s, train_s=train_s,
        train_steps_per_s=steps / train_s if train_s > 0 else None,
        train_steps_per_s_after_compile=steps_per_s_after_compile(progress),
        stopped_on_wall_budget=bool(metrics["training/stopped_on_wall_budget"]),
        max_wall_s=args.max_wall_s, eval_s=eval_s, progress=progress, final_metrics=metrics)
    summary = record["summary"]
    print(f"{args.id} Brax PPO ({args.reward}, features {args.features}) after {steps} steps "
          f"({train_s:.0f} s on {len(devices)} {jax.default_backend()} device(s)): "
          f"{summary['successes']}/{summary['episodes']} successes ({eval_s:.0f} s evaluation)")
    if args.json:
        write_report(args.json, record,
                     "python scripts/train_brax.py " + " ".join(shlex.quote(a) for a in argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
