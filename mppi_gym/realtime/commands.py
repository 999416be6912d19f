"""The command-line side of real time: ``mppi-gym run ID --realtime`` and ``mppi-gym serve``.

:func:`add_realtime_arguments` adds ``--realtime``, ``--rate``, ``--duration`` and
``--plan-timeout`` to ``run``; :func:`run_realtime` is what ``run`` does with them.
:func:`add_serve_command` registers ``serve``. The CLI builds the world and the agent (its
argument checks) and hands them over.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import signal
import sys
from collections.abc import Callable
from typing import Any

from mppi_gym.realtime.loop import RealtimeLoop
from mppi_gym.realtime.planners import (
    REALTIME_BUDGET_FRACTION,
    AgentPlanner,
    RealtimeSettings,
)
from mppi_gym.realtime.stats import EpisodeRecord, summarize_realtime
from mppi_gym.settings.arguments import positive_float

__all__ = ["add_realtime_arguments", "add_serve_command", "realtime_table", "run_realtime"]


def add_realtime_arguments(run: argparse.ArgumentParser) -> None:
    """``run``'s real-time options."""
    group = run.add_argument_group("real time (--realtime)")
    group.add_argument("--realtime", action="store_true",
                       help="step the world in wall-clock time while MPPI plans in its own "
                            "thread; the world plays the newest plan by time and brakes "
                            "without one")
    group.add_argument("--rate", type=positive_float, default=None, metavar="HZ",
                       help="planner rate (default: once per control step of the task)")
    group.add_argument("--duration", type=positive_float, default=None, metavar="S",
                       help="run episodes until S seconds have passed (the last one ends "
                            "by itself) instead of --episodes")
    group.add_argument("--plan-timeout", type=positive_float, default=None, metavar="S",
                       help="brake when no plan has come for S seconds (default: 5 planner "
                            "periods)")


def check_realtime_arguments(args: argparse.Namespace) -> None:
    """``--rate`` and the others without ``--realtime`` are a mistake (SystemExit)."""
    if not getattr(args, "realtime", False):
        given = [f"--{n.replace('_', '-')}" for n in ("rate", "duration", "plan_timeout")
                 if getattr(args, n, None) is not None]
        if given:
            raise SystemExit(f"error: {', '.join(given)} only apply with --realtime")


def realtime_table(summary: dict[str, Any]) -> str:
    """The figures of :func:`summarize_realtime` as aligned lines."""
    p, w = summary["planner"], summary["world"]
    lat, plan_lat, act = summary["latency_ms"], summary["plan_latency_ms"], summary["act_ms"]
    rows = [
        ("episodes", f"{summary['episodes']} in {summary['wall_s']:.1f} s"),
        ("successes", f"{summary['successes']} ({100 * summary['success_rate']:.1f} %)"),
        ("planner rate [Hz]", f"{p['achieved_rate_hz']:.2f} of {p['rate_hz']:g}"),
        ("deadline misses", f"{p['missed']} of {p['ticks']} ticks "
                            f"({100 * p['missed_fraction']:.2f} %; late {p['late_plans']}, "
                            f"skipped {p['skipped_ticks']}, idle {p['idle_ticks']})"),
        ("world rate [Hz]", f"{w['achieved_rate_hz']:.2f} (dt {w['dt']:g} s), late steps "
                            f"{w['late_steps']}"),
        ("brake steps", f"{w['brake_steps']} {w['brakes'] or ''}".strip()),
        ("obs->action [ms]", f"median {lat['median']:.1f}, p99 {lat['p99']:.1f}"),
        ("obs->plan [ms]", f"median {plan_lat['median']:.1f}, p99 {plan_lat['p99']:.1f}"),
        ("act [ms]", f"median {act['median']:.1f}, p99 {act['p99']:.1f}"),
    ]
    samples = summary.get("samples") or {}
    if samples:
        rows.append(("samples rolled out", f"median {samples['median']:g} of "
                     f"{samples['num_samples']}, least {samples['min']}; "
                     f"{100 * samples['short_fraction']:.1f} % of plans short "
                     "(the engine's time budget)"))
    for key in ("time_to_goal", "final_cost", "time"):
        if key in summary["metrics"] and not math.isnan(summary["metrics"][key]):
            rows.append((key, f"{summary['metrics'][key]:.4g} (mean)"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def budget_hint(summary: dict[str, Any], agent: Any) -> str | None:
    """A line for a run that missed more than 1 % of its deadlines on the ``mujoco`` engine
    without a rollout budget: how to give it one (None otherwise)."""
    planner = summary["planner"]
    if (planner["missed_fraction"] <= 0.01 or agent.engine_name != "mujoco"
            or getattr(agent.engine.settings, "budget_ms", None) is not None):
        return None
    period_ms = 1e3 / planner["rate_hz"]
    return (f"hint: {100 * planner['missed_fraction']:.1f} % of deadlines missed; "
            f"--engine-option budget_ms={REALTIME_BUDGET_FRACTION * period_ms:.0f} (the "
            f"default in real time) keeps each rollout to {REALTIME_BUDGET_FRACTION:.0%} of "
            "the planner's period, with fewer samples where a step is slow (or lower "
            "--samples)")


def run_realtime(args: argparse.Namespace, env: Any, agent: Any,
                 on_loop: Callable[[RealtimeLoop], None] | None = None) -> int:
    """``mppi-gym run ID --realtime``: the episodes in real time, the figures on stdout and
    (``--json``) in a report rewritten after every episode. 0, or 130 on Ctrl-C.
    ``on_loop(loop)``, when given, is called once the loop is built, before it runs (the
    viewer appends its ``on_plan`` / ``on_step`` hooks there)."""
    from mppi_gym.evaluation import run_record
    from mppi_gym.reports.report import IncrementalReport

    try:
        settings = RealtimeSettings(rate_hz=args.rate, timeout_s=args.plan_timeout)
        loop = RealtimeLoop(env, AgentPlanner(agent), settings)
    except (TypeError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
    if on_loop is not None:
        on_loop(loop)
    episodes = None if args.duration is not None else args.episodes
    how = (f"for {args.duration:g} s" if args.duration is not None
           else f"{args.episodes} episodes")
    print(f"{args.id}: MPPI in real time, engine {agent.engine_name}, "
          f"K={agent.config.num_samples}, T={agent.config.horizon}, planner at "
          f"{loop.rate_hz:g} Hz, world dt {loop.dt:g} s, brake after {loop.timeout_s:g} s, "
          f"{how} from seed {args.seed}", file=sys.stderr)
    report = None
    records: list[EpisodeRecord] = []
    if args.json:
        payload = {"complete": False, "stopped": None,
                   "realtime": {"rate_hz": loop.rate_hz, "timeout_s": loop.timeout_s,
                                "dt": loop.dt, "duration_s": args.duration,
                                "episodes_asked": episodes},
                   "load_average_start": list(os.getloadavg()),
                   **run_record(args.id, args.env_kwargs, agent, [])}
        command = "mppi-gym " + " ".join(shlex.quote(a) for a in args.argv)
        report = IncrementalReport(args.json, payload, command)

    def progress(i: int, record: EpisodeRecord) -> None:
        records.append(record)
        row = record.summary()
        print(f"episode {i} (seed {record.seed}): success {record.is_success}, "
              f"{record.steps} steps, {record.plans} plans, {record.missed} missed, "
              f"{row['brake_steps']} brake steps", file=sys.stderr, flush=True)
        if report is not None:
            report.add("episodes", row, summary=summarize_realtime(records))

    try:
        loop.run(episodes=episodes, seed=args.seed, duration_s=args.duration,
                 progress=progress)
    except KeyboardInterrupt:
        if report is not None:
            report.update(stopped="KeyboardInterrupt")
        print(f"stopped (KeyboardInterrupt) after {len(records)} episodes", file=sys.stderr)
        return 130
    except Exception as err:
        if report is not None:
            report.update(stopped=f"{type(err).__name__}: {err}")
        raise
    finally:
        agent.close()
        env.close()
    summary = summarize_realtime(records)
    print(f"\n{args.id} in real time ({agent.engine_name}, K={agent.config.num_samples}, "
          f"T={agent.config.horizon})")
    print(realtime_table(summary))
    hint = budget_hint(summary, agent)
    if hint:
        print(hint, file=sys.stderr)
    if report is not None:
        report.update(complete=True, load_average_end=list(os.getloadavg()))
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


# --------------------------------------------------------------------------- serve


def add_serve_command(sub: Any, world_and_agent: Callable[[argparse.Namespace],
                                                          tuple[Any, Any]]
                      ) -> argparse.ArgumentParser:
    """Register ``mppi-gym serve``; ``world_and_agent(args)`` is the CLI's builder of
    ``run`` (the same shared options, which the CLI adds to the returned parser, and the same
    checks), whose world only warms the planner up."""
    from mppi_gym.settings.arguments import positive_int

    serve = sub.add_parser(
        "serve", help="serve MPPI on a task over ZeroMQ for a robot process (the bridge)",
        description="Serve MPPI over ZeroMQ (message schema: mppi_gym.realtime.schema, "
                    "version 1). Needs pyzmq: pip install -e '.[realtime]'.")
    serve.add_argument("id", help="task id, e.g. mppi_gym/PointNav-v0")
    serve.add_argument("--bind", default="tcp://127.0.0.1:5555", metavar="ADDR",
                       help="ZeroMQ endpoint (default tcp://127.0.0.1:5555)")
    serve.add_argument("--max-message-bytes", type=positive_int, default=1 << 20,
                       help="longer requests get a too_large error reply")
    serve.add_argument("--idle-reset", type=positive_float, default=1.0, metavar="S",
                       help="forget the warm start after S s without a plan request")
    serve.set_defaults(func=lambda args: cmd_serve(args, world_and_agent))
    return serve


def cmd_serve(args: argparse.Namespace,
              world_and_agent: Callable[[argparse.Namespace], tuple[Any, Any]]) -> int:
    """Build the agent, warm it up on one observation of the world, serve until Ctrl-C."""
    from mppi_gym.realtime.server import BridgeSettings, PlannerServer, require_zmq

    try:
        require_zmq()
        settings = BridgeSettings(max_message_bytes=args.max_message_bytes,
                                  idle_reset_s=args.idle_reset)
    except (ImportError, ValueError) as err:
        raise SystemExit(f"error: {err}") from None
    env, agent = world_and_agent(args)
    try:
        obs, _ = env.reset(seed=args.seed)
        agent.act(obs)  # JIT compilation before the first client
        agent.reset()
    finally:
        env.close()
    try:
        server = PlannerServer(agent, args.bind, settings, env_id=args.id,
                               env_kwargs=args.env_kwargs)
    except ValueError as err:
        agent.close()
        raise SystemExit(f"error: {err}") from None
    print(f"serving {args.id} (MPPI, {agent.engine_name}, K={agent.config.num_samples}, "
          f"T={agent.config.horizon}) on {server.address}; Ctrl-C or SIGTERM stops",
          file=sys.stderr, flush=True)
    # SIGTERM (a service manager's stop) ends the serving loop like Ctrl-C, cleanly
    previous = signal.signal(signal.SIGTERM, lambda *_: server.stop())
    code = 0
    try:
        server.serve()
    except KeyboardInterrupt:
        code = 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        server.close()
        agent.close()
    print(f"stopped; {dict(server.counts)}", file=sys.stderr)
    return code
