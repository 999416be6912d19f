#!/usr/bin/env python
"""Train a stable-baselines3 baseline (SAC, TQC or PPO) on a registered task, then evaluate it
like MPPI.

    python scripts/train_sb3.py mppi_gym/PointNav-v0 --algo SAC --reward shaped \\
        --timesteps 100000 --out benchmarks/rl/sac_point_nav_shaped

Hyperparameters: an rl-zoo3 2.9.2 entry (``--entry``, default the algorithm's; see
``mppi_gym.agents.sb3_training.ZOO_ENTRIES``), ``--hp KEY=VALUE`` over it. One CPU thread.
OUT gets ``model.zip`` + ``model.vecnormalize.pkl`` (the checkpoint of the best learning-curve
point, seeds 10 000+), ``last.zip`` (+ statistics), ``curve.png`` and ``report.json``: the
training budget (steps, wall and CPU time, machine), the curve, and the evaluation of
``model.zip`` on seeds 0..N-1 through the one loop (``mppi_gym.evaluation.run_episodes``),
loaded as ``mppi-gym eval ID --agent sb3:OUT/model.zip`` loads it, so the report compares with
MPPI's line by line. Returns are in the training reward; success is the task's own.
"""

from __future__ import annotations

import argparse
import ast
import shlex
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.sb3_features import FEATURE_MAPS
from mppi_gym.agents.sb3_training import DEFAULT_ENTRIES, plot_curve, train
from mppi_gym.evaluate.loading import load_agent, parse_agent_spec
from mppi_gym.evaluation import results_record, run_episodes, summarize
from mppi_gym.reports.provenance import package_versions
from mppi_gym.reports.report import write_report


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
    p.add_argument("--seed", type=int, default=0, help="training seed (torch and layouts)")
    p.add_argument("--eval-every", type=int, default=10_000, help="curve spacing [steps]")
    p.add_argument("--eval-episodes", type=int, default=20, help="curve episodes per point")
    p.add_argument("--episodes", type=int, default=100, help="final evaluation: seeds 0..N-1")
    args = p.parse_args(argv)
    if min(args.timesteps, args.eval_every, args.eval_episodes, args.episodes, args.n_envs) < 1:
        p.error("--timesteps, --eval-every, --eval-episodes, --episodes and --n-envs must be "
                ">= 1")
    out = Path(args.out)
    overrides = dict(args.hp)
    if args.policy_kwarg:
        from mppi_gym.agents.sb3_training import zoo_entry

        base = dict(zoo_entry(args.algo, args.entry).kwargs.get("policy_kwargs", {}))
        overrides["policy_kwargs"] = {**base, **dict(args.policy_kwarg)}

    def show(point: Any) -> None:
        print(f"{point.steps:>8} steps {point.wall_s:7.0f} s: success {point.success_rate:.0%}, "
              f"return {point.mean_return:8.2f}, goal distance {point.mean_goal_distance:.3f}, "
              f"contact steps {point.mean_contact_steps:.1f}", flush=True)

    run = train(args.id, args.algo, args.reward, args.timesteps, out, seed=args.seed,
                entry=args.entry, overrides=overrides, eval_every=args.eval_every,
                eval_episodes=args.eval_episodes, shaping_gamma=args.shaping_gamma,
                reward_weights=dict(args.reward_weight) or None,
                env_options=dict(args.env_kwarg) or None,
                features=args.features, n_envs=args.n_envs,
                wall_limit_s=args.wall_limit, resume=args.resume, progress=show)
    label = f"{args.algo} {run.entry.split(':')[1]}, reward={args.reward}" + (
        f", features={args.features}" if args.features else "")
    plot_curve({label: run}, out / "curve.png", title=f"{args.id}: {label}")
    env = gym.make(args.id, **run.env_kwargs)
    agents = {name: load_agent(parse_agent_spec(f"sb3:{out / name}.zip"), env)
              for name in ("model", "last")}
    results = {name: run_episodes(env, agent.policy, args.episodes, seed=0)
               for name, agent in agents.items()}
    env.close()
    record = results_record(
        args.id, results["model"], policy=f"stable-baselines3 {args.algo}",
        agent=agents["model"].settings, reward=args.reward, training=run.record(),
        last_checkpoint={"agent": agents["last"].settings,
                         "summary": summarize(results["last"])},
        rl_versions=package_versions(("stable-baselines3", "sb3-contrib", "torch")))
    write_report(out / "report.json", record,
                 "python scripts/train_sb3.py " + " ".join(shlex.quote(a) for a in argv))
    for name, res in results.items():
        print(f"{args.id} {args.algo} {name} ({run.trained_steps} steps, {run.wall_s:.0f} s): "
              f"{sum(r.is_success for r in res)}/{len(res)} successes on seeds "
              f"0-{args.episodes - 1}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
