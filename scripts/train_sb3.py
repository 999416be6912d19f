#!/usr/bin/env python
"""Train a stable-baselines3 baseline (SAC, TQC or PPO) on a registered task, then evaluate it
like MPPI; or sweep training seeds, one after another or as Ray tasks.

    python scripts/train_sb3.py mppi_gym/PointNav-v0 --algo SAC --reward shaped \\
        --timesteps 100000 --out benchmarks/rl/sac_point_nav_shaped
    python scripts/train_sb3.py mppi_gym/PointNav-v0 --seeds 0-4 --ray --out runs/sac_sweep

Hyperparameters: an rl-zoo3 2.9.2 entry (``--entry``, default the algorithm's; see
``mppi_gym.agents.sb3_training.ZOO_ENTRIES``), ``--hp KEY=VALUE`` over it. One CPU thread.
OUT gets ``model.zip`` + ``model.vecnormalize.pkl`` (the checkpoint of the best learning-curve
point, seeds 10 000+), ``last.zip`` (+ statistics), ``curve.png`` and ``report.json``: the
training budget (steps, wall and CPU time, machine), the curve, and the evaluation of
``model.zip`` on seeds 0..N-1 through the one loop (``mppi_gym.evaluation.run_episodes``),
loaded as ``mppi-gym eval ID --agent sb3:OUT/model.zip`` loads it, so the report compares with
MPPI's line by line. Returns are in the training reward; success is the task's own.

``--seeds LIST`` (``0,1,2``, ``0-4``) trains one such run per training seed into
``OUT/seed<N>/`` and writes ``OUT/sweep.json``: every seed's success rate and return with their
mean and spread (``mppi_gym.evaluate.sb3_runs``). ``--ray [ADDRESS]`` runs the seeds as Ray
tasks of ``--ray-cores`` CPUs each (default 1, also the run's torch threads; each report names
the worker's machine); with one thread a seed gives the same run with or without Ray. A seed
that fails is recorded in ``sweep.json`` (exit status 1) and the others finish.
"""

from __future__ import annotations

import argparse
import ast
import shlex
import sys
from typing import Any

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.sb3_features import FEATURE_MAPS
from mppi_gym.agents.sb3_training import DEFAULT_ENTRIES
from mppi_gym.cluster.options import add_ray_arguments, cluster_options
from mppi_gym.evaluate.sb3_runs import SB3Run, seed_list, sweep_seeds, train_and_report


def hyperparameter(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with VALUE a Python literal (``gamma=0.99``, ``net_arch=[256,256]``)."""
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return key, value  # a plain string, e.g. ent_coef=auto


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("id")
    p.add_argument("--algo", default="SAC", choices=sorted(DEFAULT_ENTRIES))
    p.add_argument("--reward", default="shaped", choices=("cost", "shaped"))
    p.add_argument("--timesteps", type=int, default=100_000)
    p.add_argument("--out", required=True, help="folder for checkpoints, curve and report")
    p.add_argument("--entry", default=None, help="rl-zoo3 entry, e.g. HalfCheetah-v4")
    p.add_argument("--hp", type=hyperparameter, action="append", default=[],
                   metavar="KEY=VALUE", help="hyperparameter over the entry's (repeatable)")
    p.add_argument("--policy-kwarg", type=hyperparameter, action="append", default=[],
                   metavar="KEY=VALUE", help="policy_kwargs entry over the entry's")
    p.add_argument("--shaping-gamma", type=float, default=None,
                   help="the shaped reward's potential discount (default: the algorithm's)")
    p.add_argument("--reward-weight", type=hyperparameter, action="append", default=[],
                   metavar="KEY=VALUE", help="a shaped-reward weight over the task's, e.g. "
                   "contact=10 (repeatable)")
    p.add_argument("--env-kwarg", type=hyperparameter, action="append", default=[],
                   metavar="KEY=VALUE", help="a task option for gym.make, e.g. start=B "
                   "(repeatable; recorded in the report, so evaluate with the same)")
    p.add_argument("--features", default=None, choices=sorted(FEATURE_MAPS),
                   help="the policy sees the observation through this feature map")
    p.add_argument("--n-envs", type=int, default=1,
                   help="worlds stepped together; SAC/TQC update gradient_steps per vector step")
    p.add_argument("--wall-limit", type=float, default=None, metavar="SECONDS",
                   help="stop training after this long, then evaluate and save as at the end")
    p.add_argument("--resume", default=None, metavar="ZIP",
                   help="go on training this checkpoint of an earlier run (same id, reward and "
                        "features; see train(resume=...)): --timesteps more steps")
    p.add_argument("--seed", type=int, default=None, help="training seed (torch and layouts; "
                   "default 0)")
    p.add_argument("--seeds", type=seed_list, default=None, metavar="LIST",
                   help="sweep: one run per training seed (0,1,2 or 0-4) into OUT/seed<N>/")
    p.add_argument("--eval-every", type=int, default=10_000, help="curve spacing [steps]")
    p.add_argument("--eval-episodes", type=int, default=20, help="curve episodes per point")
    p.add_argument("--episodes", type=int, default=100, help="final evaluation: seeds 0..N-1")
    add_ray_arguments(p, jobs="training seeds")
    args = p.parse_args(argv)
    if min(args.timesteps, args.eval_every, args.eval_episodes, args.episodes, args.n_envs) < 1:
        p.error("--timesteps, --eval-every, --eval-episodes, --episodes and --n-envs must be "
                ">= 1")
    if args.seeds is not None and args.seed is not None:
        p.error(f"--seed {args.seed} and --seeds {','.join(map(str, args.seeds))}: give one")
    if args.seeds is not None and args.resume:
        p.error(f"--resume {args.resume} goes on from one run's checkpoint; it takes no --seeds")
    options = cluster_options(args)
    if options is not None and args.seeds is None:
        p.error("--ray runs a seed sweep on Ray workers: add --seeds LIST")
    overrides = dict(args.hp)
    if args.policy_kwarg:
        from mppi_gym.agents.sb3_training import zoo_entry

        base = dict(zoo_entry(args.algo, args.entry).kwargs.get("policy_kwargs", {}))
        overrides["policy_kwargs"] = {**base, **dict(args.policy_kwarg)}
    try:
        run = SB3Run(args.id, args.algo, args.reward, args.timesteps, seed=args.seed or 0,
                     entry=args.entry, overrides=overrides, eval_every=args.eval_every,
                     eval_episodes=args.eval_episodes, episodes=args.episodes,
                     shaping_gamma=args.shaping_gamma,
                     reward_weights=dict(args.reward_weight) or None,
                     env_options=dict(args.env_kwarg) or None, features=args.features,
                     n_envs=args.n_envs, wall_limit_s=args.wall_limit, resume=args.resume)
    except ValueError as err:
        p.error(str(err))
    command = "python scripts/train_sb3.py " + " ".join(shlex.quote(a) for a in argv)
    if args.seeds is not None:
        return sweep(run, args.seeds, args.out, command, options)

    def show(point: Any) -> None:
        print(f"{point.steps:>8} steps {point.wall_s:7.0f} s: success {point.success_rate:.0%}, "
              f"return {point.mean_return:8.2f}, goal distance {point.mean_goal_distance:.3f}, "
              f"contact steps {point.mean_contact_steps:.1f}", flush=True)

    row = train_and_report(run, args.out, command, progress=show)
    for name, rate in (("model", row["success_rate"]), ("last", row["last_success_rate"])):
        print(f"{args.id} {args.algo} {name} ({row['trained_steps']} steps, "
              f"{row['wall_s']:.0f} s): {round(rate * row['episodes'])}/{row['episodes']} "
              f"successes on seeds 0-{args.episodes - 1}")
    return 0


def sweep(run: SB3Run, seeds: list[int], out: str, command: str, options: Any) -> int:
    """The seed sweep, here or on Ray workers; 1 where a seed failed, 2 where no cluster."""
    def echo(line: str) -> None:
        print(line, flush=True)

    if options is None:
        doc = sweep_seeds(run, seeds, out, command, echo=echo)
    else:
        from mppi_gym.cluster.ray_backend import Cluster, ClusterError

        try:
            with Cluster(options) as cluster:
                doc = sweep_seeds(run, seeds, out, command, cluster=cluster, echo=echo)
        except ClusterError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    rate, ret = doc["success_rate"], doc["mean_return"]
    print(f"{run.env_id} {run.algo} over {rate['count']}/{len(seeds)} seeds: success "
          f"{rate['mean']:.0%} +- {rate['std']:.0%}, return {ret['mean']:.2f} +- {ret['std']:.2f}"
          + (f"; failed seeds {doc['failed']}" if doc["failed"] else ""))
    return 1 if doc["failed"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
