"""``mppi-gym``: list the tasks, run MPPI on one, evaluate a saved RL policy, benchmark engines.

    mppi-gym list
    mppi-gym run mppi_gym/PointNav-v0 --episodes 100 --seed 0 --json benchmarks/point_nav.json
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

from mppi_gym.engines import ENGINE_CHOICES
from mppi_gym.envs import ENV_SPECS


def _check_id(env_id: str) -> None:
    known = [s.id for s in ENV_SPECS]
    if env_id not in known:
        raise SystemExit(f"error: unknown task id {env_id!r}; registered ids: {', '.join(known)}"
                         " (see `mppi-gym list`)")


def cmd_list(_: argparse.Namespace) -> int:
    width = max(len(s.id) for s in ENV_SPECS)
    for spec in ENV_SPECS:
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
    from mppi_gym.agents import MPPIAgent
    from mppi_gym.envs import task_for_id
    from mppi_gym.evaluation import run_episodes, run_record, write_report

    try:
        task = task_for_id(args.id, **args.env_kwargs)
    except (TypeError, ValueError) as err:  # a bad --env-kwarg: say so without a traceback
        raise SystemExit(f"error: {args.id}: {err}") from err
    overrides: dict[str, Any] = {"seed": args.seed}
    if args.samples is not None:
        overrides["num_samples"] = args.samples
    if args.horizon is not None:
        overrides["horizon"] = args.horizon
    try:
        config = dataclasses.replace(task.mppi, **overrides)
    except ValueError as err:
        raise SystemExit(f"error: {err}") from err
    agent = MPPIAgent(task, config, engine=args.engine)
    print(f"{args.id}: MPPI with engine {agent.engine_name}, K={config.num_samples}, "
          f"T={config.horizon}, {args.episodes} episodes from seed {args.seed}", file=sys.stderr)
    try:
        results = run_episodes(args.id, agent, args.episodes, args.seed,
                               env_kwargs=args.env_kwargs, progress=_Progress(args.episodes))
    finally:
        agent.close()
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
    run.set_defaults(func=cmd_run)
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
