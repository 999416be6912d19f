"""``mppi-gym``: list the tasks, run MPPI on one, benchmark, profile and soak the engines, view.

    mppi-gym list
    mppi-gym run mppi_gym/PointNav-v0 --episodes 100 --seed 0 --json benchmarks/point_nav.json
    mppi-gym run mppi_gym/PandaPush-v0 --engine warp --engine-option iterations=4
    mppi-gym run mppi_gym/PointNav-v0 --realtime --rate 25 --duration 60
    mppi-gym serve mppi_gym/PointNav-v0 --bind tcp://127.0.0.1:5555
    mppi-gym bench --engines warp,mjx --ks 1024 --agent mppi_gym/PandaPush-v0 --json b.json
    mppi-gym profile --env mppi_gym/PandaPush-v0 --k 1024 --agent --json p.json
    mppi-gym soak --env mppi_gym/PointNav-v0 --calls 100000 --json soak.json
    mppi-gym view mppi_gym/PointNav-v0 --samples 64 --port 8080
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from mppi_gym.bench.commands import add_bench_command
from mppi_gym.bench.profile import add_profile_command
from mppi_gym.bench.soak import add_soak_command
from mppi_gym.cli_args import ALL, Shared, add_shared_arguments, env_kwargs
from mppi_gym.envs.registry import TASKS, task_spec
from mppi_gym.evaluate.commands import add_eval_command
from mppi_gym.paper.reproduce import add_reproduce_command
from mppi_gym.realtime.commands import (
    add_realtime_arguments,
    add_serve_command,
    check_realtime_arguments,
    run_realtime,
)
from mppi_gym.realtime.planners import realtime_rollout_budget
from mppi_gym.reports.report import output_path
from mppi_gym.settings.arguments import positive_int
from mppi_gym.viewer.commands import (
    add_view_command,
    add_viewer_arguments,
    check_viewer_arguments,
    realtime_viewer,
)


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


def _world_and_agent(args: argparse.Namespace) -> tuple[Any, Any]:
    """The world and the planner of ``run``, ``serve`` and ``view`` from the shared options;
    every mistake in them fails here, before the first episode, as ``SystemExit("error:
    ...")`` (one line, exit status 2)."""
    from mppi_gym.envs.builder import BuildError, build_world_and_planner

    def realtime_budget(task: Any, engine: str, settings: Any) -> Any:
        # Real time plans less rather than late: a rollout budget that follows the rate.
        rate = args.rate if args.rate is not None else 1.0 / task.control_dt
        settings, line = realtime_rollout_budget(engine, settings, rate)
        print(f"real time: {line}", file=sys.stderr)
        return settings

    given = {item.partition("=")[0].strip() for item in args.engine_option}
    tune = (realtime_budget if getattr(args, "realtime", False) and "budget_ms" not in given
            else None)
    try:
        return build_world_and_planner(
            args.id, env_kwargs=args.env_kwargs, seed=args.seed,
            task_planner_options=args.planner_option, planner=args.planner,
            planner_settings=args.planner_setting, engine=args.engine,
            engine_options=args.engine_option, num_samples=args.samples,
            horizon=args.horizon, tune_engine_settings=tune)
    except BuildError as err:
        raise SystemExit(f"error: {err}") from None


class _Episodes:
    """``run_episodes``' progress callback: keeps every finished episode, rewrites the report
    (when there is one) with it and its running summary, and draws the progress line."""

    def __init__(self, total: int) -> None:
        self.results: list[Any] = []
        self.report: Any = None  # an IncrementalReport with --json
        self.progress = _Progress(total)

    def __call__(self, i: int, result: Any) -> None:
        from mppi_gym.evaluation import summarize

        self.results.append(result)
        if self.report is not None:
            self.report.add("episodes", result.summary(), summary=summarize(self.results))
        self.progress(i, result)

    def stopped(self, why: str, args: argparse.Namespace) -> None:
        """The run ended before its last episode: keep what finished, and say so."""
        from mppi_gym.evaluation import summarize

        if self.progress.tty:
            print(file=sys.stderr)  # end the progress line
        if self.results:
            print(_table(summarize(self.results)))
        where = ""
        if self.report is not None:
            self.report.update(stopped=why)
            where = f"; {args.json} holds them, marked incomplete"
        print(f"stopped ({why.splitlines()[0]}) after {len(self.results)} of {args.episodes} "
              f"episodes{where}", file=sys.stderr)


def cmd_run(args: argparse.Namespace) -> int:
    """MPPI on ``args.id`` for ``args.episodes`` episodes. 0 when all ran; on Ctrl-C (130) or
    an error (raised on, with its traceback) the finished episodes stay in the report, which
    says that the run is incomplete and why. A report the system refuses to write is one
    ``error:`` line (status 2)."""
    _check_id(args.id)
    check_realtime_arguments(args)
    check_viewer_arguments(args)
    from mppi_gym.evaluation import run_episodes, run_record, summarize
    from mppi_gym.reports.report import IncrementalReport, ReportWriteError

    env, agent = _world_and_agent(args)
    if args.realtime:  # the world in wall-clock time, the planner in its own thread
        with realtime_viewer(args, env, agent) as on_loop:  # --viewer: the page on its hooks
            return run_realtime(args, env, agent, on_loop=on_loop)
    config = agent.config
    print(f"{args.id}: {type(agent).name} with engine {agent.engine_name}, "
          f"K={config.num_samples}, T={config.horizon}, {args.episodes} episodes from seed "
          f"{args.seed}", file=sys.stderr)
    episodes = _Episodes(args.episodes)
    try:
        if args.json:
            command = "mppi-gym " + " ".join(shlex.quote(a) for a in args.argv)
            # Written now and after every episode: "complete" turns true after the last one,
            # "stopped" says why a run ended early (null while it runs).
            payload = {"complete": False, "stopped": None,
                       **run_record(args.id, args.env_kwargs, agent, [])}
            episodes.report = IncrementalReport(args.json, payload, command)
        run_episodes(env, agent, args.episodes, args.seed, progress=episodes)
    except ReportWriteError as err:  # the path passed its check, the system refused later
        raise SystemExit(f"error: {err} (after {len(episodes.results)} of {args.episodes} "
                         "episodes)") from None
    except KeyboardInterrupt:
        episodes.stopped("KeyboardInterrupt", args)
        return 130
    except Exception as err:  # recorded in the report, then raised on with its traceback
        episodes.stopped(f"{type(err).__name__}: {err}", args)
        raise
    finally:
        agent.close()
        env.close()
    print(f"\n{args.id} ({agent.engine_name}, K={config.num_samples}, T={config.horizon})")
    print(_table(summarize(episodes.results)))
    if episodes.report is not None:
        episodes.report.update(complete=True)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``error: ...`` on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mppi-gym", description=__doc__,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)  # each a _Parser too
    sub.add_parser("list", help="list the registered task ids").set_defaults(func=cmd_list)

    run = sub.add_parser("run", help="run MPPI on a task and summarize the episodes")
    run.add_argument("id", help="task id, e.g. mppi_gym/PointNav-v0 (see `mppi-gym list`)")
    run.add_argument("--episodes", type=positive_int, default=10)
    run.add_argument("--json", default=None, type=output_path, metavar="PATH",
                     help="write the results as JSON (checked first, rewritten after every "
                          "episode)")
    add_shared_arguments(run)
    add_realtime_arguments(run)
    add_viewer_arguments(run)
    run.set_defaults(func=cmd_run)
    add_shared_arguments(add_serve_command(sub, _world_and_agent),
                         dataclasses.replace(ALL, seed_help="the planner's seed (and the "
                                             "warm-up episode's)"))
    add_shared_arguments(add_view_command(sub, _world_and_agent))
    for command in add_eval_command(sub):  # eval and compare: --agent names the planner
        add_shared_arguments(command, Shared(
            planner=False, planner_settings="qualified",
            seed_help="episode i uses seed + i; also the planners' and the random agent's "
                      "seed"))
    add_shared_arguments(add_soak_command(sub), Shared(planner=False, planner_settings="",
                                                       planner_options=False))
    add_shared_arguments(add_profile_command(sub), Shared(  # warp only, one K
        engine=False, horizon=False, samples_default=1024, planner=False,
        planner_settings="", planner_options=False, env_kwargs=False,
        seed_help="the world's reset and the controls"))
    add_shared_arguments(add_reproduce_command(sub), Shared(  # each row has its own world
        horizon=False, seed=False, engine_options=False, planner=False, planner_settings="",
        planner_options=False, env_kwargs=False))
    add_shared_arguments(add_bench_command(sub), Shared(  # it sweeps engines and Ks itself
        engine=False, samples=False, horizon=False, engine_options=False, planner=False,
        planner_settings="", planner_options=False, env_kwargs=False,
        seed_help="seeds the push variants and the controls (default 0)"))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The ``mppi-gym`` command. A mistake in the arguments, caught before any work where it
    can be, is one line ``error: ...`` on stderr and exit status 2; Ctrl-C is status 130."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = argv
    try:
        args.env_kwargs = env_kwargs(getattr(args, "env_kwarg", []))
    except ValueError as err:
        parser.error(str(err))
    try:
        return int(args.func(args))
    except SystemExit as stop:
        if isinstance(stop.code, str):  # the commands' `raise SystemExit("error: ...")`
            print(stop.code, file=sys.stderr)
            return 2
        raise
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
