"""``mppi-gym soak``: many ``act`` calls in an ordinary episode loop; does anything drift?

A soak runs ``obs = env.step(agent.act(obs))`` for ``calls`` control steps, resetting the world
(seeds ``seed, seed + 1, ...``) and the agent at every episode end, as :mod:`mppi_gym.evaluation`
does. Every ``window`` calls it records the act times of the window (``time.perf_counter``
around ``agent.act`` only), the process's RSS and the number of live JAX arrays. After the
first ``warmup_calls`` calls nothing should change, and the summary checks three things:

- memory: RSS at most ``rss_growth_pct`` (5 %) above the first window after warm-up, in every
  later window (the largest growth is the verdict, so a leak freed late still shows);
- act time: the Theil-Sen line through the window medians (robust to a minority of windows
  slowed by other processes) changes by less than ``act_trend_pct`` (10 %) from the first
  window to the last: well above the scatter of the line on a shared CPU, yet crossed by a
  per-call cost that grows with the call count (a growing cache, list or graph);
- compilation: no XLA compilation after warm-up (JAX's public ``jax.monitoring`` events,
  :data:`COMPILE_EVENT`, which also fire for executables loaded from the persistent cache).
  The update after the rollout is jitted for every engine, ``mujoco`` included.

The summary (:func:`summarize_windows`) is a pure function of the window rows.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax
import jax.monitoring
import numpy as np

from mppi_gym.bench.timing import rss_bytes
from mppi_gym.envs.registry import env_id_argument
from mppi_gym.settings.arguments import non_negative_int, positive_int

__all__ = ["COMPILE_EVENT", "TRACE_EVENT", "CompileCounter", "SoakThresholds",
           "add_soak_command", "cmd_soak", "read_rss_mib", "soak", "summarize_windows",
           "theil_sen"]

# Emitted by jax._src.dispatch around every backend (XLA) compilation, as a duration event
# with the function's name (``fun_name``); the trace event fires for every jaxpr trace.
COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
TRACE_EVENT = "/jax/core/compile/jaxpr_trace_duration"
MIB = 2.0**20
MAX_FIT_POINTS = 500  # Theil-Sen over more windows uses an evenly spaced subset


@dataclass(frozen=True)
class SoakThresholds:
    """Pass limits: RSS growth and |act-time trend| in percent, compilations after warm-up."""

    rss_growth_pct: float = 5.0
    act_trend_pct: float = 10.0
    compiles_after_warmup: int = 0


def read_rss_mib() -> tuple[float, str]:
    """(RSS in MiB, its source): ``/proc/self/statm`` (current), else ``getrusage``'s
    ``ru_maxrss`` (the peak so far: it can show growth but never a fall), else (nan, "none")."""
    current = rss_bytes()
    if current > 0:
        return current / MIB, "statm"
    try:
        peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    except (OSError, ValueError):
        return math.nan, "none"
    scale = 1.0 if sys.platform == "darwin" else 1024.0  # macOS reports bytes
    return peak_kib * scale / MIB, "ru_maxrss_peak"


class CompileCounter:
    """Counts JAX compilations and traces while open (``with CompileCounter() as c``).

    ``phase`` names what is running (set it to ``"after_warmup"`` after warm-up); every event
    is counted under the phase it happened in, with the compiled function's name.
    """

    def __init__(self) -> None:
        self.phase = "warmup"
        self.compiles: dict[str, list[str]] = {}
        self.traces: dict[str, int] = {}

    def _listener(self, event: str, duration_secs: float, **kwargs: str | int) -> None:
        if event == COMPILE_EVENT:
            self.compiles.setdefault(self.phase, []).append(str(kwargs.get("fun_name", "?")))
        elif event == TRACE_EVENT:
            self.traces[self.phase] = self.traces.get(self.phase, 0) + 1

    def count(self, phase: str) -> int:
        return len(self.compiles.get(phase, []))

    def record(self) -> dict[str, Any]:
        """Compilations by phase, the (first 50) functions compiled in each, traces by phase."""
        return {"warmup": self.count("warmup"), "after_warmup": self.count("after_warmup"),
                "warmup_functions": self.compiles.get("warmup", [])[:50],
                "after_warmup_functions": self.compiles.get("after_warmup", [])[:50],
                "traces": dict(self.traces)}

    def __enter__(self) -> CompileCounter:
        jax.monitoring.register_event_duration_secs_listener(self._listener)
        return self

    def __exit__(self, *exc: object) -> None:
        jax.monitoring.unregister_event_duration_listener(self._listener)


# --------------------------------------------------------------------------- the summary


def theil_sen(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray
              ) -> tuple[float, float]:
    """(slope, intercept): the median of the pairwise slopes, the median of y - slope x."""
    xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if xa.size > MAX_FIT_POINTS:
        keep = np.linspace(0, xa.size - 1, MAX_FIT_POINTS).round().astype(int)
        xa, ya = xa[keep], ya[keep]
    i, j = np.triu_indices(xa.size, k=1)
    dx = xa[j] - xa[i]
    ok = dx != 0
    if not ok.any():
        return 0.0, float(np.median(ya))
    slope = float(np.median((ya[j] - ya[i])[ok] / dx[ok]))
    return slope, float(np.median(ya - slope * xa))


def _verdict(value: float, threshold: float, passed: bool) -> dict[str, Any]:
    return {"value": value, "threshold": threshold, "passed": bool(passed)}


def summarize_windows(windows: Sequence[Mapping[str, Any]], *, compiles_after_warmup: int,
                      thresholds: SoakThresholds = SoakThresholds()) -> dict[str, Any]:
    """The summary and verdicts of window rows (``start_call``, ``end_call``, ``warmup``,
    ``median_ms``, ``rss_mib``), of which at least two after warm-up; a pure function.

    Returns ``rss`` (MiB: the first post-warm-up window's as baseline, last, max;
    ``growth_pct`` last vs first, ``max_growth_pct``), ``act_ms`` (window medians and their
    ``trend``: slopes in ms per 10^4 calls, the Theil-Sen line at the first and last window and
    its ``relative_change_pct``), ``verdicts`` (value, threshold, passed each) and ``passed``.
    """
    post = [w for w in windows if not w["warmup"]]
    if len(post) < 2:
        raise ValueError(f"the summary needs at least 2 windows after warm-up, got {len(post)}")
    rss = np.array([w["rss_mib"] for w in post], dtype=float)
    base = rss[0]
    growth, max_growth = 100.0 * (rss[-1] - base) / base, 100.0 * (np.max(rss) - base) / base
    x = np.array([0.5 * (w["start_call"] + w["end_call"]) for w in post])
    y = np.array([w["median_ms"] for w in post], dtype=float)
    slope, intercept = theil_sen(x, y)
    first, last = intercept + slope * x[0], intercept + slope * x[-1]
    trend = 100.0 * (last - first) / first if first > 0 else math.inf
    ols_slope = float(np.polyfit(x, y, 1)[0])
    verdicts = {
        # NaN (no RSS reading) fails: a soak that cannot see memory proves nothing about it.
        "rss_growth": _verdict(float(max_growth), thresholds.rss_growth_pct,
                               bool(max_growth < thresholds.rss_growth_pct)),
        "act_time_trend": _verdict(float(trend), thresholds.act_trend_pct,
                                   bool(abs(trend) < thresholds.act_trend_pct)),
        "recompilation": _verdict(compiles_after_warmup, thresholds.compiles_after_warmup,
                                  compiles_after_warmup <= thresholds.compiles_after_warmup),
    }
    return {
        "post_warmup_windows": len(post),
        "rss": {"baseline_mib": float(base), "last_mib": float(rss[-1]),
                "max_mib": float(np.max(rss)), "growth_pct": float(growth),
                "max_growth_pct": float(max_growth)},
        "act_ms": {"median_of_window_medians": float(np.median(y)),
                   "min_window_median": float(y.min()), "max_window_median": float(y.max()),
                   "trend": {"theil_sen_ms_per_1e4_calls": 1e4 * slope,
                             "least_squares_ms_per_1e4_calls": 1e4 * ols_slope,
                             "first_predicted_ms": float(first),
                             "last_predicted_ms": float(last),
                             "relative_change_pct": float(trend)}},
        "compiles_after_warmup": compiles_after_warmup,
        "verdicts": verdicts,
        "passed": all(v["passed"] for v in verdicts.values()),
    }


# --------------------------------------------------------------------------- the run


def window_bounds(calls: int, warmup_calls: int, window: int) -> list[tuple[int, int]]:
    """[start, end) of every window: warm-up cut into ``window``-sized pieces (the last one
    ends at ``warmup_calls``), then the rest from ``warmup_calls`` (the last may be short)."""
    starts = sorted({*range(0, warmup_calls, window), *range(warmup_calls, calls, window)})
    return list(zip(starts, [*starts[1:], calls], strict=True))


def check_soak_args(calls: int, warmup_calls: int, window: int) -> None:
    """Raise a ValueError naming the bad value unless two full windows follow warm-up."""
    if window <= 0:
        raise ValueError(f"window must be >= 1 call, got window={window}")
    if warmup_calls < 0:
        raise ValueError(f"warmup_calls must be >= 0, got warmup_calls={warmup_calls}")
    if calls - warmup_calls < 2 * window:
        raise ValueError(f"calls={calls} must be at least warmup_calls={warmup_calls} plus two "
                         f"windows of window={window}: the checks compare windows after warm-up")


def soak(env_id: str, *, engine: str = "auto", calls: int = 100_000, seed: int = 0,
         warmup_calls: int = 1000, window: int = 1000, settings: Any = None,
         engine_options: Sequence[str] = (), env_kwargs: Mapping[str, Any] | None = None,
         thresholds: SoakThresholds = SoakThresholds(), json_path: str | Path | None = None,
         command: str | None = None, echo: Callable[[str], None] | None = None,
         **config: Any) -> dict[str, Any]:
    """Soak an MPPI agent of ``env_id`` for ``calls`` ``act`` calls; the report as a dict.

    Args:
        env_id: a registered id; ``env_kwargs`` go to ``gym.make``.
        engine, settings, **config: as :func:`~mppi_gym.envs.registry.make_agent` takes them
            (``config``: MPPIConfig fields, e.g. ``num_samples=64``; ``seed`` defaults to
            ``seed``, as ``mppi-gym run`` does); ``engine_options``: ``KEY=VALUE`` fields over
            ``settings`` (default: the task's settings for the engine).
        calls, warmup_calls, window: the run's length, the calls before the checks start, and
            calls per window row; at least two full windows must follow warm-up.
        seed: episode i resets the world with ``seed + i``.
        json_path: where to write the report, rewritten after every window (an interrupted
            soak keeps what it measured); ``command`` is recorded in it; ``echo(line)`` per window.

    Returns:
        ``date, command, machine`` (provenance), the run's parameters and settings,
        ``windows`` (calls ``[start_call, end_call)``, ``warmup``, ``median_ms``, ``p95_ms``,
        ``mean_ms``, ``max_ms``, ``rss_mib``, ``live_arrays``, ``episodes``, ``compiles``,
        ``wall_s``, ``loadavg_1min``), ``episodes``, ``compiles`` (:meth:`CompileCounter.record`),
        ``act_ms_after_warmup``, ``summary`` (:func:`summarize_windows`), ``passed``, ``status``.
    """
    check_soak_args(calls, warmup_calls, window)
    import gymnasium as gym

    from mppi_gym.engines import resolve_engine
    from mppi_gym.envs.registry import make_agent
    from mppi_gym.reports.report import IncrementalReport, report_document
    from mppi_gym.settings import replace_from_strings

    name = resolve_engine(engine)
    config.setdefault("seed", seed)
    env = gym.make(env_id, **dict(env_kwargs or {}))
    agent = None
    report: IncrementalReport | None = None
    doc: dict[str, Any] | None = None
    with CompileCounter() as compiles:
        try:
            task = env.unwrapped.task  # type: ignore[attr-defined]
            base = settings if settings is not None else task.planner.engine(name)
            engine_settings = replace_from_strings(base, list(engine_options))
            agent = make_agent(env, engine=name, settings=engine_settings, **config)
            payload: dict[str, Any] = {
                "kind": "soak", "status": "running", "env_id": env_id,
                "env_kwargs": dict(env_kwargs or {}), "engine": agent.engine_name,
                "jax_backend": jax.default_backend(), "calls": calls,
                "warmup_calls": warmup_calls, "window": window, "seed": seed,
                "engine_settings": asdict(engine_settings),
                "config": asdict(agent.config),
                "thresholds": asdict(thresholds),
                "measurement": {"act_time": "time.perf_counter around agent.act only",
                                "rss_source": read_rss_mib()[1], "compile_event": COMPILE_EVENT},
                "rss_before_mib": read_rss_mib()[0], "first_act_s": None, "windows": [],
                "episodes": {}, "compiles": {}, "summary": None, "passed": None}
            cmd = command or f"mppi_gym.bench.soak.soak({env_id!r}, calls={calls})"
            report = IncrementalReport(json_path, payload, cmd) if json_path else None
            doc = report.doc if report is not None else report_document(payload, cmd)
            _soak_loop(env, agent, doc, compiles, seed,
                       window_bounds(calls, warmup_calls, window),
                       report.write if report is not None else (lambda: None), echo)
            doc["summary"] = summarize_windows(
                doc["windows"], compiles_after_warmup=compiles.count("after_warmup"),
                thresholds=thresholds)
            doc["passed"] = doc["summary"]["passed"]
            doc["status"] = "done"
        except BaseException as err:
            if report is not None and doc is not None:
                doc["status"] = f"error: {type(err).__name__}: {err}"
                report.write()
            raise
        finally:
            if agent is not None:
                agent.close()
            env.close()
    if report is not None:
        report.write()
    assert doc is not None
    return doc


def _soak_loop(env: Any, agent: Any, doc: dict[str, Any], compiles: CompileCounter, seed: int,
               bounds: list[tuple[int, int]], flush: Callable[[], None],
               echo: Callable[[str], None] | None) -> None:
    """The episode loop of :func:`soak`, filling ``doc``'s windows, episodes and compiles."""
    calls = bounds[-1][1]
    warmup_calls = doc["warmup_calls"]
    # Every page written now, so the buffer's own pages do not show as growth later.
    times_ms = np.full(calls, np.nan)
    episodes = {"completed": 0, "successes": 0, "terminated": 0, "truncated": 0}
    obs, _ = env.reset(seed=seed)
    agent.reset()
    start_wall = time.perf_counter()
    for start, end in bounds:
        compiles.phase = "warmup" if start < warmup_calls else "after_warmup"
        before = compiles.count(compiles.phase)
        for i in range(start, end):
            t0 = time.perf_counter()
            action = agent.act(obs)
            times_ms[i] = 1e3 * (time.perf_counter() - t0)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                episodes["completed"] += 1
                episodes["successes"] += int(bool(info.get("is_success", False)))
                episodes["terminated"] += int(bool(terminated))
                episodes["truncated"] += int(bool(truncated and not terminated))
                obs, _ = env.reset(seed=seed + episodes["completed"])
                agent.reset()
        if doc["first_act_s"] is None:
            doc["first_act_s"] = float(times_ms[0]) / 1e3
        chunk = times_ms[start:end]
        row = {"start_call": start, "end_call": end, "warmup": start < warmup_calls,
               "median_ms": float(np.median(chunk)), "p95_ms": float(np.percentile(chunk, 95)),
               "mean_ms": float(chunk.mean()), "max_ms": float(chunk.max()),
               "rss_mib": read_rss_mib()[0], "live_arrays": len(jax.live_arrays()),
               "episodes": episodes["completed"], "wall_s": time.perf_counter() - start_wall,
               "loadavg_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
               "compiles": compiles.count(compiles.phase) - before}
        doc["windows"].append(row)
        doc["episodes"] = dict(episodes)
        doc["compiles"] = compiles.record()
        flush()
        if echo is not None:
            echo(f"calls {start:>7}-{end:<7} act median {row['median_ms']:.3f} ms, p95 "
                 f"{row['p95_ms']:.3f} ms, RSS {row['rss_mib']:.1f} MiB, episodes "
                 f"{row['episodes']}, compiles {row['compiles']}"
                 f"{' (warm-up)' if row['warmup'] else ''}")
    post = times_ms[warmup_calls:]
    doc["act_ms_after_warmup"] = {"median": float(np.median(post)), "mean": float(post.mean()),
                                  "p95": float(np.percentile(post, 95)), "count": post.size}


# --------------------------------------------------------------------------- the command


def add_soak_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``soak`` to the CLI's subparsers (``parser.add_subparsers()``'s result); the CLI
    adds the shared options (engine, K, T, seed, ...: :mod:`mppi_gym.cli_args`)."""

    p = subparsers.add_parser(
        "soak", help="many act calls in an episode loop: memory, act-time drift, recompiles",
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  mppi-gym soak --env mppi_gym/PointNav-v0 --engine mujoco "
               "--calls 100000 --json benchmarks/soak_point_nav.json")
    p.add_argument("--env", type=env_id_argument, default="mppi_gym/PointNav-v0",
                   help="registered task id (default mppi_gym/PointNav-v0)")
    p.add_argument("--calls", type=positive_int, default=100_000, help="act calls (default 1e5)")
    p.add_argument("--warmup", type=non_negative_int, default=1000,
                   help="calls before the checks start (default 1000)")
    p.add_argument("--window", type=positive_int, default=1000,
                   help="calls per window row (default 1000)")
    p.add_argument("--max-rss-growth", type=float, default=SoakThresholds.rss_growth_pct,
                   metavar="PCT", help="RSS growth limit after warm-up (default 5)")
    p.add_argument("--max-act-trend", type=float, default=SoakThresholds.act_trend_pct,
                   metavar="PCT", help="act-time trend limit over the run (default 10)")
    p.add_argument("--json", required=True, type=Path, metavar="PATH",
                   help="where to write the report (rewritten after every window)")
    p.set_defaults(func=cmd_soak)
    return p


def cmd_soak(args: argparse.Namespace) -> int:
    """Run the soak of ``args``; 0 when every verdict passed, else 1."""
    config = {k: v for k, v in (("num_samples", args.samples), ("horizon", args.horizon))
              if v is not None}
    argv = getattr(args, "argv", None)
    command = "mppi-gym " + shlex.join(argv if argv is not None else sys.argv[1:])
    thresholds = SoakThresholds(args.max_rss_growth, args.max_act_trend)
    try:
        check_soak_args(args.calls, args.warmup, args.window)
        doc = soak(args.env, engine=args.engine, calls=args.calls, seed=args.seed,
                   warmup_calls=args.warmup, window=args.window,
                   engine_options=args.engine_option, env_kwargs=args.env_kwargs,
                   thresholds=thresholds, json_path=args.json, command=command,
                   echo=lambda line: print(line, flush=True), **config)
    except (TypeError, ValueError) as err:
        raise SystemExit(f"error: {err}") from err
    for name, v in doc["summary"]["verdicts"].items():
        print(f"{name}: {v['value']:.4g} (limit {v['threshold']:g}) "
              f"{'pass' if v['passed'] else 'FAIL'}")
    print(f"wrote {args.json}")
    return 0 if doc["passed"] else 1
