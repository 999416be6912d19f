"""``mppi-gym``: list the tasks, run MPPI on one, benchmark and profile the engines.

    mppi-gym list
    mppi-gym run mppi_gym/PointNav-v0 --episodes 100 --seed 0 --json benchmarks/point_nav.json
    mppi-gym run mppi_gym/PandaPush-v0 --engine warp --engine-option iterations=4
    mppi-gym bench --engines warp,mjx --ks 1024 --agent mppi_gym/PandaPush-v0 --json b.json
    mppi-gym profile --env mppi_gym/PandaPush-v0 --k 1024 --agent --json p.json
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import math
import shlex
import sys
from collections.abc import Sequence
from typing import Any

from mppi_gym.bench.commands import add_bench_command
from mppi_gym.bench.profile import add_profile_command
from mppi_gym.engines import ENGINE_CHOICES
from mppi_gym.envs.registry import TASKS, task_spec


def _check_id(env_id: str) -> None:
    try:
        task_spec(env_id)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None


def cmd_list(_: argparse.Namespace) -> int:
    width = max(len(s.id) for s in TASKS)
    for spec in TASKS:
        print(f"{spec.id:<{width}}  {spec.summary}")
    return 0


class _Progress:
    """A one-line progress bar on stderr (no dependency; silent when stderr is not a tty)."""

    def __init__(self, total: int) -> None:
        self.total = total
        self.successes = 0
        self.tty = sys.stderr.isatty()

    def __call__(self, i: int, result: Any) -> None:
        self.successes += int(result.is_success)
        done = i + 1
        bar = "#" * int(30 * done / self.total)
        line = (f"[{bar:<30}] {done}/{self.total} episodes, {self.successes} successes, "
                f"last act {1e3 * sorted(result.act_times_s)[len(result.act_times_s) // 2]:.1f} ms")
        if self.tty:
            print("\r" + line, end="" if done < self.total else "\n", file=sys.stderr, flush=True)
        elif done == self.total or done % max(1, self.total // 10) == 0:
            print(line, file=sys.stderr, flush=True)


def _table(summary: dict[str, Any]) -> str:
    rows = [("episodes", f"{summary['episodes']}"),
            ("successes", f"{summary['successes']} ({100 * summary['success_rate']:.1f} %)")]
    for key, stats in summary["metrics"].items():
        if key == "is_success":
            continue
        mean = stats["mean"]
        if math.isnan(mean):
            continue
        rows.append((key, f"{mean:.4g} +- {stats['std']:.3g}  (n={stats['count']})"))
    act = summary["act_ms"]
    rows.append(("act time [ms]", f"median {act['median']:.2f}, p95 {act['p95']:.2f}"))
    width = max(len(r[0]) for r in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def cmd_run(args: argparse.Namespace) -> int:
    _check_id(args.id)
    import gymnasium as gym

    from mppi_gym.agents import MPPIAgent
    from mppi_gym.bench.report import write_report
    from mppi_gym.engines import resolve_engine
    from mppi_gym.evaluation import run_episodes, run_record
    from mppi_gym.settings import replace_from_strings

    try:
        env = gym.make(args.id, **args.env_kwargs)
    except (TypeError, ValueError) as err:  # a bad --env-kwarg: say so without a traceback
        raise SystemExit(f"error: {args.id}: {err}") from err
    task = env.unwrapped.task  # type: ignore[attr-defined]
    overrides: dict[str, Any] = {"seed": args.seed}
    if args.samples is not None:
        overrides["num_samples"] = args.samples
    if args.horizon is not None:
        overrides["horizon"] = args.horizon
    try:
        config = dataclasses.replace(task.mppi, **overrides)
        engine = resolve_engine(args.engine)
        settings = replace_from_strings(task.planner.engine(engine), args.engine_option)
    except (TypeError, ValueError) as err:
        env.close()
        raise SystemExit(f"error: {err}") from err
    agent = MPPIAgent(task, config, engine=engine, settings=settings)
    print(f"{args.id}: MPPI with engine {agent.engine_name}, K={config.num_samples}, "
          f"T={config.horizon}, {args.episodes} episodes from seed {args.seed}", file=sys.stderr)
    try:
        results = run_episodes(env, agent, args.episodes, args.seed,
                               progress=_Progress(args.episodes))
    finally:
        agent.close()
        env.close()
    record = run_record(args.id, args.env_kwargs, agent, results)
    print(f"\n{args.id} ({agent.engine_name}, K={config.num_samples}, T={config.horizon})")
    print(_table(record["summary"]))
    if args.json:
        command = "mppi-gym " + " ".join(shlex.quote(a) for a in args.argv)
        write_report(args.json, record, command)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mppi-gym", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the registered task ids").set_defaults(func=cmd_list)

    run = sub.add_parser("run", help="run MPPI on a task and summarize the episodes")
    run.add_argument("id", help="task id, e.g. mppi_gym/PointNav-v0 (see `mppi-gym list`)")
    run.add_argument("--engine", default="auto", choices=ENGINE_CHOICES,
                     help="rollout engine; auto = warp on a CUDA GPU, else mujoco")
    run.add_argument("--samples", type=int, default=None, help="K rollouts (task default)")
    run.add_argument("--horizon", type=int, default=None, help="T control steps (task default)")
    run.add_argument("--episodes", type=int, default=10)
    run.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    run.add_argument("--json", default=None, metavar="PATH", help="write the results as JSON")
    run.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                     help="passed to gym.make, e.g. goal_pose=2 (VALUE as a Python literal)")
    run.add_argument("--engine-option", action="append", default=[], metavar="KEY=VALUE",
                     help="a field of the engine's settings over the task's, e.g. "
                          "iterations=4 or device=cpu for warp (see mppi_gym.settings)")
    run.set_defaults(func=cmd_run)
    add_bench_command(sub)
    add_profile_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = argv
    args.env_kwargs = {}
    for item in getattr(args, "env_kwarg", []):
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            parser.error(f"--env-kwarg wants KEY=VALUE, got {item!r}")
        try:
            args.env_kwargs[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            args.env_kwargs[key] = value  # a bare word is a string
    if getattr(args, "episodes", 1) < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
