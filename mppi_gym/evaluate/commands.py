"""``mppi-gym eval`` and ``mppi-gym compare``: agents on a task, with a report, plots and videos.

    mppi-gym eval mppi_gym/PointNav-v0 --agent mppi --episodes 20 --out runs/mppi
    mppi-gym eval mppi_gym/PointNav-v0 --agent sb3:ppo.zip --episodes 20 --video 2 --out runs/ppo
    mppi-gym compare mppi_gym/PointNav-v0 --agents mppi,sb3:ppo.zip,random --out runs/cmp
    mppi-gym compare mppi_gym/PointNav-v0 --agents mppi,ps,cem --out runs/planners
    mppi-gym eval mppi_gym/PointNav-v0 --agent my_planners:BestFew --out runs/best_few

Every agent runs through the one evaluation loop (:func:`mppi_gym.evaluation.run_episodes`) on
episodes ``seed, seed + 1, ...`` of the same world (``--batch-episodes``: :mod:`.batch_eval`),
with a recorder
(:class:`~mppi_gym.evaluate.trace.TraceRecorder`) for the plots and videos. ``--out DIR``
gets ``episodes.json`` (rewritten after every episode: date, command, machine, the agents'
specs and settings, their summaries, one record per episode), the PNG plots of
:mod:`~mppi_gym.evaluate.plots` and, with ``--video K``, ``videos/LABEL_seedS.mp4`` for the
first K episodes of each agent. stdout gets a table (or, with ``--json``, the summaries as
JSON); stderr a progress bar when it is a terminal and ``--json`` is off.

Every mistake that can be found before the first episode is (an unknown agent, a checkpoint
that is missing or not a policy for this id, ``--episodes 0``, an unwritable ``--out``, no
offscreen GL for ``--video``): one line ``error: ...`` and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mppi_gym.cluster.options import add_ray_arguments, cluster_options
from mppi_gym.cluster.ray_backend import ClusterError
from mppi_gym.envs.registry import env_id_argument
from mppi_gym.evaluate.batch_eval import add_batch_argument, check_batch_options, run_agent
from mppi_gym.evaluate.plots import AgentRun, plot_all, time_to_success
from mppi_gym.evaluate.records import episode_record, safe_label
from mppi_gym.reports.report import check_output_path, mean_std
from mppi_gym.settings.arguments import non_negative_int, positive_int

__all__ = ["add_eval_command", "output_dir", "progress_enabled", "summary_table"]

REPORT = "episodes.json"
EVAL_EXTRAS = {"matplotlib": "matplotlib", "tqdm": "tqdm"}
VIDEO_EXTRAS = {"imageio": "imageio", "imageio_ffmpeg": "imageio-ffmpeg"}


def output_dir(text: str) -> Path:
    """An argparse type: a folder the report, plots and videos can be written into."""
    folder = Path(text)
    try:
        check_output_path(folder / REPORT)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"--out {text}: {err}") from None
    return folder


def _agent_specs(text: str) -> list[Any]:
    from mppi_gym.evaluate.loading import parse_agent_specs

    try:
        return parse_agent_specs(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _agent_spec(text: str) -> list[Any]:
    specs = _agent_specs(text)
    if len(specs) != 1:
        raise argparse.ArgumentTypeError(f"eval runs one agent, got {len(specs)}; use compare")
    return specs


def _options(p: argparse.ArgumentParser) -> None:
    p.add_argument("id", type=env_id_argument,
                   help="task id, e.g. mppi_gym/PointNav-v0 (see `mppi-gym list`)")
    p.add_argument("--out", required=True, type=output_dir, metavar="DIR",
                   help="folder for episodes.json, the plots and the videos")
    p.add_argument("--episodes", type=positive_int, default=10, help="episodes per agent")
    p.add_argument("--video", type=non_negative_int, default=0, metavar="K",
                   help="MP4s of the first K episodes of each agent (offscreen GL)")
    add_batch_argument(p)
    p.add_argument("--json", action="store_true",
                   help="the summaries as JSON on stdout, no table and no progress bar")
    add_ray_arguments(p)
    p.add_argument("--no-plots", action="store_true",
                   help="write the report (and videos) only, no PNG plots: for sweeps that "
                        "keep only the numbers")


def add_eval_command(subparsers: Any) -> tuple[argparse.ArgumentParser, argparse.ArgumentParser]:
    """Add ``eval`` and ``compare`` to the CLI's subparsers; the CLI adds the shared options
    (engine, K, T, seed, ...: :mod:`mppi_gym.cli_args`) to both returned parsers."""
    forms = ("a sampling planner (mppi, ps, cem, annealed, risk, or one of your own: "
             "MODULE:CLASS or FILE.py:CLASS), random, sb3:PATH, sb3:ALGO:PATH (PPO, A2C, SAC, "
             "TD3) or brax:PATH")
    examples = "examples:\n" + __doc__.split("\n\n")[1]
    p = subparsers.add_parser(
        "eval", help="evaluate one agent: report, summary table, plots, videos",
        description="Evaluate one agent on a task: report, summary table, plots, videos.",
        epilog=examples, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", dest="agents", type=_agent_spec, default="mppi",
                   metavar="SPEC", help=f"{forms} (default mppi)")
    _options(p)
    p.set_defaults(func=cmd_eval)
    c = subparsers.add_parser(
        "compare", help="evaluate several agents on the same seeds, side by side",
        description="Evaluate several agents on the same seeds: one report, table and plots.",
        epilog=examples, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("--agents", required=True, type=_agent_specs, metavar="LIST",
                   help=f"comma list of {forms}")
    _options(c)
    c.set_defaults(func=cmd_eval)
    return p, c


# --------------------------------------------------------------------------- records, table


def _same_keys(rows: list[dict[str, Any]]) -> None:
    """Give every row every key any row has (None where it had none): one schema for all."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    for r in rows:
        for k in keys:
            r.setdefault(k, None)


def summary_table(runs: Sequence[AgentRun]) -> str:
    """Agents side by side: success rate, return, every metric (mean ± std over episodes),
    time to success and act-time percentiles."""
    from mppi_gym.evaluation import summarize

    pm = "±" if "utf" in (getattr(sys.stdout, "encoding", "") or "").lower() else "+-"

    def stat(values: Sequence[float | None]) -> str:
        return mean_std(values, pm=pm)

    summaries = [summarize(r.results) for r in runs]
    rows: list[tuple[str, list[str]]] = [
        ("episodes", [str(s["episodes"]) for s in summaries]),
        ("success rate", [f"{s['successes']}/{s['episodes']} ({100 * s['success_rate']:.1f} %)"
                          for s in summaries]),
        ("return", [stat([r.episode_return for r in run.results]) for run in runs]),
        ("time to success [s]", [stat([time_to_success(r, run.traces[0].dt if run.traces
                                                         else 1.0) for r in run.results])
                                 for run in runs]),
        ("control effort", [stat([float(np.mean(t.effort)) if t.effort else None
                                  for t in run.traces]) for run in runs])]
    keys = sorted({k for s in summaries for k in s["metrics"]} - {"is_success"})
    for key in keys:
        rows.append((key, [stat([r.metrics.get(key, np.nan) for r in run.results])
                           for run in runs]))
    for q in ("p50", "p95", "p99"):
        rows.append((f"act time {q} [ms]", [f"{s['act_ms'][q]:.2f}" for s in summaries]))
    head = ["", *[r.label for r in runs]]
    widths = [max(len(head[0]), *(len(name) for name, _ in rows))]
    widths += [max(len(head[i + 1]), *(len(cells[i]) for _, cells in rows))
               for i in range(len(runs))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)).rstrip()]
    lines += ["  ".join(c.ljust(w) for c, w in zip([name, *cells], widths, strict=True)).rstrip()
              for name, cells in rows]
    return "\n".join(lines)


# --------------------------------------------------------------------------- the command


def progress_enabled(stream: Any, json_output: bool) -> bool:
    """Draw a progress bar on ``stream``: only on a terminal, never under ``--json``."""
    isatty = getattr(stream, "isatty", None)
    return bool(isatty is not None and isatty() and not json_output)


def _check_extras(video: bool) -> None:
    needed = {**EVAL_EXTRAS, **(VIDEO_EXTRAS if video else {})}
    missing = [pip for module, pip in needed.items() if importlib.util.find_spec(module) is None]
    if missing:
        raise SystemExit(f"error: mppi-gym eval needs {', '.join(missing)}: "
                         "pip install 'mppi_gym[eval]'")


def _world(args: argparse.Namespace) -> Any:
    from mppi_gym.envs.builder import BuildError, make_world

    kwargs = dict(args.env_kwargs)
    if args.video:
        kwargs["render_mode"] = "rgb_array"
    try:
        return make_world(args.id, env_kwargs=kwargs, seed=args.seed)
    except BuildError as err:
        raise SystemExit(f"error: {err}") from None


def _setup(args: argparse.Namespace) -> tuple[Any, list[Any]]:
    """The world and the agents; every mistake found here is ``SystemExit("error: ...")``."""
    from mppi_gym.evaluate.loading import PLANNER_KINDS, AgentOptions, load_agent
    from mppi_gym.evaluate.video import check_rendering, prepare_offscreen_gl, release_renderer
    from mppi_gym.settings import replace_from_strings

    if not any(s.planner is not None for s in args.agents) and (
            args.samples is not None or args.horizon is not None or args.engine_option
            or args.planner_setting or args.planner_option):
        raise SystemExit("error: --samples, --horizon, --engine-option, --planner-setting and "
                         "--planner-option set a sampling planner, and no agent is one "
                         f"({', '.join(PLANNER_KINDS)}, or MODULE:CLASS)")
    _check_extras(bool(args.video))
    if args.video:
        try:
            prepare_offscreen_gl()
        except ValueError as err:
            raise SystemExit(f"error: {err}") from None
    env = _world(args)
    try:  # the planners' model copies only (every planner agent's alike): the world keeps its own
        task = env.unwrapped.task
        task.planner = replace_from_strings(task.planner, args.planner_option)
    except ValueError as err:
        env.close()
        raise SystemExit(f"error: --planner-option: {err}") from None
    options = AgentOptions(engine=args.engine, num_samples=args.samples, horizon=args.horizon,
                           engine_options=tuple(args.engine_option),
                           planner_settings=tuple(args.planner_setting), seed=args.seed,
                           agents=tuple(args.agents), episodes=args.batch_episodes)
    agents: list[Any] = []
    try:
        if args.video:
            check_rendering(env, args.seed)
        for spec in args.agents:
            agents.append(load_agent(spec, env, options))
    except (TypeError, ValueError, ImportError) as err:
        for agent in agents:
            agent.close()
        env.close()
        release_renderer(env)
        raise SystemExit(f"error: {err}") from None
    return env, agents


def _strict(x: Any) -> Any:
    """``x`` with NaN and infinite floats as None: strict JSON for a pipeline."""
    if isinstance(x, dict):
        return {k: _strict(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_strict(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def cmd_eval(args: argparse.Namespace) -> int:
    """Run every agent of ``args.agents`` (eval: one) and write the report, plots, videos.
    0 when all ran; 130 after Ctrl-C (the finished episodes kept, the report marked)."""
    from tqdm import tqdm

    from mppi_gym.evaluate.trace import TraceRecorder
    from mppi_gym.evaluate.video import Mp4Writer, release_renderer, render_frame
    from mppi_gym.evaluation import summarize
    from mppi_gym.reports.report import IncrementalReport, ReportWriteError

    ray_options = cluster_options(args)  # a --ray-* option without --ray fails here
    check_batch_options(args, ray=ray_options is not None)
    cluster: Any = None
    if ray_options is not None:
        # Joined first: Ray missing or an address that does not answer is one line before
        # anything is built, and Ray starts its processes before JAX runs here.
        from mppi_gym.evaluate.distributed import open_cluster

        cluster = open_cluster(ray_options, args)
    try:
        env, agents = _setup(args)
    except BaseException:
        if cluster is not None:
            cluster.__exit__(None, None, None)
        raise
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:  # the folder passed its check, the system refused now
        for agent in agents:
            agent.close()
        env.close()
        if cluster is not None:
            cluster.__exit__(None, None, None)
        raise SystemExit(f"error: --out {out}: cannot make the folder: "
                         f"{err.strerror or err}") from None
    fps = float(env.metadata.get("render_fps") or 30)
    dt = float(env.unwrapped.dt)
    quiet = args.json
    entries = [{"label": a.spec.label, "spec": a.spec.text, "kind": a.spec.kind,
                "settings": a.settings, "summary": None} for a in agents]
    try:
        report = IncrementalReport(out / REPORT, {
            "complete": False, "stopped": None, "env_id": args.id,
            "env_kwargs": args.env_kwargs, "seed": args.seed,
            "episodes_per_agent": args.episodes, "batch_episodes": args.batch_episodes,
            "agents": entries, "episodes": [],
            "files": [], **({"cluster": cluster.describe()} if cluster else {})},
            "mppi-gym " + shlex.join(args.argv))
    except ReportWriteError as err:
        for agent in agents:
            agent.close()
        env.close()
        if cluster is not None:
            cluster.__exit__(None, None, None)
        raise SystemExit(f"error: {err}") from None
    show = progress_enabled(sys.stderr, args.json)
    runs: list[AgentRun] = []
    recorder: TraceRecorder | None = None
    code = 0
    try:
        if cluster is not None:
            from mppi_gym.evaluate.distributed import run_on_cluster

            run_on_cluster(cluster, args, agents, entries, runs, report, fps, dt, show)
        else:
            for agent, entry in zip(agents, entries, strict=True):
                label = agent.spec.label

                def open_video(seed: int, label: str = label) -> Mp4Writer:
                    return Mp4Writer(out / "videos" / f"{safe_label(label)}_seed{seed}.mp4", fps)

                recorder = TraceRecorder(args.video, open_video, render_frame)
                run = AgentRun(label, [], [] if args.batch_episodes > 1 else recorder.traces)
                runs.append(run)
                if not quiet:
                    print(f"{args.id}: {label}, {args.episodes} episodes from seed {args.seed}",
                          file=sys.stderr)
                with tqdm(total=args.episodes, desc=label, unit="episode", file=sys.stderr,
                          disable=not show, dynamic_ncols=True) as bar:

                    def done(i: int, result: Any, run: AgentRun = run, entry: dict = entry,
                             bar: Any = bar) -> None:
                        run.results.append(result)
                        trace = run.traces[i]
                        entry["summary"] = summarize(run.results)
                        report.add("episodes", episode_record(run.label, result, dt, trace.video,
                                                              out, trace.effort))
                        bar.update(1)
                        bar.set_postfix(successes=sum(r.is_success for r in run.results))

                    run_agent(args, env, agent.policy, recorder, run.traces, done,
                              lambda: _world(args))
    except ReportWriteError as err:  # the path passed its check, the system refused later
        raise SystemExit(f"error: {err}") from None
    except ClusterError as err:  # e.g. an episode that kept killing its workers
        report.update(stopped=f"{type(err).__name__}: {err}")
        raise SystemExit(f"error: {err}") from None
    except KeyboardInterrupt:
        report.doc["stopped"] = "KeyboardInterrupt"
        code = 130
    except Exception as err:  # recorded in the report, then raised on with its traceback
        report.update(stopped=f"{type(err).__name__}: {err}")
        raise
    finally:
        if recorder is not None:
            recorder.close_video()
        for agent in agents:
            agent.close()
        env.close()
        release_renderer(env)
        if cluster is not None:
            report.doc["cluster"] = cluster.describe()
            cluster.__exit__(None, None, None)
    files = [] if args.no_plots else [str(p.relative_to(out)) for p in plot_all(runs, out)]
    files += sorted(str(t.video.relative_to(out)) for r in runs for t in r.traces if t.video)
    _same_keys(report.doc["episodes"])
    report.update(complete=code == 0, files=files)
    finished = [r for r in runs if r.results]
    if args.json:
        print(json.dumps(_strict({"env_id": args.id, "out": str(out), "complete": code == 0,
                                  "summaries": {r.label: summarize(r.results) for r in finished},
                                  "files": files})))
    elif finished:
        print(f"\n{args.id}, seeds {args.seed}..{args.seed + args.episodes - 1}")
        print(summary_table(finished))
        print(f"wrote {out / REPORT} and {', '.join(files)} in {out}", file=sys.stderr)
    if code:
        print(f"stopped (KeyboardInterrupt); {out / REPORT} holds the finished episodes, "
              "marked incomplete", file=sys.stderr)
    return code
