"""``mppi-gym bench``: time the rollout engines on the same batches and check them against
``mujoco``; optionally time whole MPPI iterations of registered tasks.

:func:`add_bench_command` registers the subcommand on the CLI's subparsers; the run itself is
:func:`cmd_bench`.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from mppi_gym.bench.scenes import CONES, PUSH_HORIZON, PUSH_SUBSTEPS
from mppi_gym.bench.variants import EngineVariant, available_engines
from mppi_gym.envs.registry import env_id_argument
from mppi_gym.reports.report import output_path
from mppi_gym.settings import ENGINE_SETTINGS, replace_from_strings
from mppi_gym.settings.arguments import non_negative_int, positive_int

EXAMPLES = """\
examples:
  mppi-gym bench --json benchmarks/engines.json
  mppi-gym bench --engines mujoco,warp --engine-option warp.device=cpu --ks 8 --repeats 3 \\
      --json /tmp/b.json
  mppi-gym bench --engines warp --variant it5:warp.iterations=5 --ks 1024 --json b.json
  mppi-gym bench --model scene.xml --agent mppi_gym/PointNav-v0 --json b.json
"""

NOTE = ("times are wall-clock ms per call of engine.rollout (K x T control steps, results on "
        "the device and complete); first_call_s includes compilation")


# --------------------------------------------------------------------------- argument types


def _engines(text: str) -> list[str]:
    """``mujoco,warp`` -> ["mujoco", "warp"], each known and installed."""
    names = [e.strip() for e in text.split(",") if e.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected a comma list of engines, got {text!r}")
    unknown = [e for e in names if e not in ENGINE_SETTINGS]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown engines {unknown}; choose from "
                                         f"{', '.join(ENGINE_SETTINGS)}")
    known = available_engines()
    missing = [e for e in names if e not in known]
    if missing:
        raise argparse.ArgumentTypeError(
            f"engines {missing} are not installed here (available: {', '.join(known)}); "
            "for warp: pip install 'mppi_gym[gpu]'")
    return list(dict.fromkeys(names))


def _ks(text: str) -> list[int]:
    try:
        ks = [int(k) for k in text.split(",") if k.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, e.g. 256,1024, got {text!r}") from None
    if not ks or any(k < 1 for k in ks):
        raise argparse.ArgumentTypeError(f"every K must be an integer >= 1, got {text!r}")
    return ks


def engine_option(text: str) -> tuple[str, str]:
    """``warp.iterations=5`` -> ("warp", "iterations=5"), checked against WarpSettings."""
    head, sep, value = text.partition("=")
    engine, dot, key = head.strip().partition(".")
    if not sep or not dot or not key:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not ENGINE.KEY=VALUE, e.g. warp.device=cpu or mujoco.nthread=4")
    if engine not in ENGINE_SETTINGS:
        raise argparse.ArgumentTypeError(f"{text!r}: unknown engine {engine!r}; choose from "
                                         f"{', '.join(ENGINE_SETTINGS)}")
    item = f"{key.strip()}={value.strip()}"
    try:
        replace_from_strings(ENGINE_SETTINGS[engine](), [item])
    except (TypeError, ValueError) as err:
        raise argparse.ArgumentTypeError(f"{text!r}: {err}") from None
    return engine, item


def variant_spec(text: str) -> tuple[str, str, tuple[str, ...]]:
    """``it5:warp.iterations=5,warp.nconmax=16`` -> ("it5", "warp", (items...)).

    The name ends at the last ``:`` before the first ``=``, so names like ``warp[16:64]`` and
    values like ``cuda:0`` both work.
    """
    eq = text.find("=")
    cut = (text[:eq] if eq >= 0 else text).rfind(":")
    name, rest = text[:max(cut, 0)].strip(), text[cut + 1:]
    if cut < 0 or not name or not rest.strip():
        raise argparse.ArgumentTypeError(
            f"{text!r} is not NAME:ENGINE.KEY=VALUE,..., e.g. it5:warp.iterations=5")
    parsed = [engine_option(item) for item in rest.split(",") if item.strip()]
    engines = {engine for engine, _ in parsed}
    if len(engines) != 1:
        raise argparse.ArgumentTypeError(
            f"{text!r}: one variant sets one engine, got {sorted(engines)}; give one --variant "
            "per engine")
    return name, engines.pop(), tuple(item for _, item in parsed)


# --------------------------------------------------------------------------- the parser


def add_bench_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``bench`` to the CLI's subparsers (``parser.add_subparsers()``'s result); the CLI
    adds ``--seed`` from the shared options (:mod:`mppi_gym.cli_args`)."""
    p = subparsers.add_parser(
        "bench", help="time the rollout engines and check them against mujoco",
        description=__doc__.split("\n\n")[0], epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", required=True, type=output_path, metavar="PATH",
                   help="where to write the results (checked first, rewritten after every "
                        "row)")
    p.add_argument("--engines", type=_engines, default=None, metavar="LIST",
                   help="comma list of mujoco,mjx,warp (default: mujoco, plus mjx and warp "
                        "when JAX sees a GPU)")
    p.add_argument("--ks", type=_ks, default=[256, 1024, 4096], metavar="LIST",
                   help="comma list of K (default 256,1024,4096)")
    p.add_argument("--engine-option", action="append", default=[], type=engine_option,
                   metavar="ENGINE.KEY=VALUE",
                   help="a field of that engine's settings for every row of it (and, for "
                        "mujoco, the reference), e.g. warp.device=cpu, warp.nconmax=16, "
                        "mujoco.nthread=4; for --agent over the task's own settings")
    p.add_argument("--variant", action="append", default=[], type=variant_spec,
                   metavar="NAME:ENGINE.KEY=VALUE,...",
                   help="also time ENGINE with these fields (over its --engine-option ones), "
                        "its rows named NAME, e.g. it5:warp.iterations=5")
    p.add_argument("--model", action="append", default=[], type=Path, metavar="FILE",
                   help="also bench this MJCF file (from its first keyframe, at rest)")
    p.add_argument("--horizon", type=positive_int, default=PUSH_HORIZON,
                   help=f"T for --model files (the push scene uses {PUSH_HORIZON})")
    p.add_argument("--substeps", type=positive_int, default=PUSH_SUBSTEPS,
                   help=f"substeps for --model files (the push scene uses {PUSH_SUBSTEPS})")
    p.add_argument("--push-variants", type=positive_int, default=4, metavar="V",
                   help="model variants of the push scene (default 4)")
    p.add_argument("--cone", choices=tuple(CONES), default="elliptic",
                   help="friction cone of the push scene (default elliptic)")
    p.add_argument("--no-push", action="store_true", help="skip the built-in push scene")
    p.add_argument("--repeats", type=positive_int, default=20,
                   help="timed calls per row (default 20)")
    p.add_argument("--warmup", type=non_negative_int, default=3,
                   help="untimed calls after the first (default 3)")
    p.add_argument("--no-check", dest="check", action="store_false",
                   help="skip the equivalence checks against the mujoco engine")
    p.add_argument("--agent", action="append", default=[], type=env_id_argument, metavar="ENV_ID",
                   help="also time MPPIAgent.act on this registered task")
    p.add_argument("--table", action="store_true",
                   help="the latency table instead: for every --agent task (default: all "
                        "registered) x engine x K, act, the bare rollout and their floor, "
                        "median and p99; also rewrites LATENCY.md beside --json")
    p.add_argument("--table-seconds", type=float, default=10.0, metavar="S",
                   help="--table: act, rollout and floor take turns, 10 rounds, then more "
                        "until S seconds or 200 rounds (default 10)")
    p.add_argument("--agent-horizon", type=positive_int, default=None,
                   help="T for --agent (default: the task's)")
    p.set_defaults(func=cmd_bench)
    return p


def engine_variants(engines: list[str], options: list[tuple[str, str]],
                    variants: list[tuple[str, str, tuple[str, ...]]]
                    ) -> tuple[list[EngineVariant], EngineVariant]:
    """The rows' engine variants and the mujoco reference, from the parsed options.

    Raises:
        SystemExit: a variant name used twice, or options for an engine nothing runs.
    """
    by_engine: dict[str, list[str]] = {}
    for engine, item in options:
        by_engine.setdefault(engine, []).append(item)
    rows = [EngineVariant(e, e, tuple(by_engine.get(e, ()))) for e in engines]
    for name, engine, items in variants:
        if name in {v.label for v in rows}:
            raise SystemExit(f"error: --variant name {name!r} is taken (rows so far: "
                             f"{', '.join(v.label for v in rows)}); pick another name")
        if engine not in available_engines():
            raise SystemExit(f"error: --variant {name}: engine {engine!r} is not installed "
                             f"here (available: {', '.join(available_engines())})")
        rows.append(EngineVariant(name, engine, (*by_engine.get(engine, ()), *items)))
    # mujoco's options also set the reference, which runs whenever another engine is checked.
    unused = sorted(set(by_engine) - {v.engine for v in rows} - {"mujoco"})
    if unused:
        raise SystemExit(f"error: --engine-option given for {', '.join(unused)}, which no row "
                         "runs; add it to --engines or drop the option")
    reference = EngineVariant("mujoco", "mujoco", tuple(by_engine.get("mujoco", ())))
    return rows, reference


# --------------------------------------------------------------------------- the run


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the benchmark of ``args`` (see :func:`add_bench_command`); 0 when every row ran and
    every check passed, else 1."""
    # Before JAX starts its GPU client: JAX must not take 75 % of the card, which Warp shares,
    # and memory use is part of what is measured.
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    import jax

    from mppi_gym.bench.agents import bench_agents
    from mppi_gym.bench.rollouts import RunOptions, bench_scene
    from mppi_gym.bench.scenes import file_scene, push_scene
    from mppi_gym.bench.tables import summary
    from mppi_gym.bench.variants import gpu_present
    from mppi_gym.reports.report import IncrementalReport

    engines = args.engines
    if engines is None:
        engines = available_engines() if gpu_present() else ["mujoco"]
    variants, reference = engine_variants(engines, args.engine_option, args.variant)
    if args.table:
        return _latency_table(args, variants)
    try:
        scenes = [] if args.no_push else [push_scene(args.push_variants, args.seed, args.cone)]
        scenes += [file_scene(path, args.horizon, args.substeps) for path in args.model]
    except ValueError as err:
        raise SystemExit(f"error: {err}") from err
    options = RunOptions(repeats=args.repeats, warmup=args.warmup, seed=args.seed,
                         check=args.check, reference=reference)
    payload: dict[str, Any] = {
        "jax_devices": [str(d) for d in jax.devices()],
        "engines": [v.label for v in variants],
        "variants": {v.label: {"engine": v.engine, "options": list(v.options),
                               "settings": dataclasses.asdict(v.settings())}
                     for v in variants},
        "reference": {"engine": "mujoco", "options": list(reference.options),
                      "settings": dataclasses.asdict(reference.settings())}
        if args.check else None,
        "scenes": [{"name": s.name, "source": s.source, "V": len(s.variants), "T": s.horizon,
                    "substeps": s.substeps} for s in scenes],
        "note": NOTE,
        "rollout": [],
        "agent": [],
    }
    argv = getattr(args, "argv", None)
    command = "mppi-gym " + shlex.join(argv if argv is not None else sys.argv[1:])
    report = IncrementalReport(args.json, payload, command)
    print(f"gpu: {report.doc['machine']['gpu']}; engines: {', '.join(payload['engines'])}; "
          f"K: {args.ks}", flush=True)

    def echo(line: str) -> None:
        print(line, flush=True)

    for scene in scenes:
        bench_scene(scene, variants, args.ks, options, report, echo)
    if args.agent:
        bench_agents(args.agent, variants, args.ks, options, args.agent_horizon, report, echo)
    print(summary(report.doc))
    print(f"wrote {args.json}")
    rows = report.doc["rollout"] + report.doc["agent"]
    failed = [r for r in rows if "error" in r or not r.get("check", {"passed": True})["passed"]]
    return 1 if failed else 0


def _latency_table(args: argparse.Namespace, variants: list[EngineVariant]) -> int:
    """``bench --table``: the latency rows into ``--json``, then LATENCY.md beside it."""
    from mppi_gym.bench.latency import TimingBudget, latency_row, row_line, write_markdown
    from mppi_gym.envs.registry import TASKS
    from mppi_gym.reports.report import IncrementalReport

    env_ids = args.agent or [spec.id for spec in TASKS]
    budget = TimingBudget(seconds=args.table_seconds, warmup=args.warmup)
    argv = getattr(args, "argv", None)
    command = "mppi-gym " + shlex.join(argv if argv is not None else sys.argv[1:])
    report = IncrementalReport(args.json, {"latency": [], "note": (
        "act: MPPIAgent.act; rollout: the agent's engine alone; floor: raw mujoco.rollout of "
        "the same variants on the same threads, or a plain MuJoCo Warp graph")}, command)
    failed = 0
    for env_id in env_ids:
        for k in args.ks:
            for variant in variants:
                row = latency_row(env_id, variant, k, budget, seed=args.seed)
                report.add("latency", row)
                failed += "error" in row
                print(row_line(row), flush=True)
    print(f"wrote {args.json} and {write_markdown(Path(args.json).parent)}")
    return 1 if failed else 0
