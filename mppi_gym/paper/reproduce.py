"""``mppi-gym reproduce``: every experiment of the paper that has a task, and its tables.

    mppi-gym reproduce                          # every row missing on this machine's engine
    mppi-gym reproduce --engine warp --only 4,5 # the Panda push tables on a GPU
    mppi-gym reproduce --quick --only 1_point_nav --out /tmp/smoke
    mppi-gym reproduce --import benchmarks/cpu/reach_mujoco_kdefault.json
    mppi-gym reproduce --report                 # the tables from the runs there, nothing run
    mppi-gym reproduce --ray auto               # each row's episodes on a Ray cluster's workers

Each row of :mod:`~mppi_gym.paper.rows` runs on the chosen engine through the one evaluation
loop into ``OUT/runs/<row>_<engine>.json`` (:mod:`~mppi_gym.paper.execute`); a row whose run
is there, complete and made with the row's settings is kept, so a full run can be made in
pieces and on several machines (``--force`` makes it again). ``--import`` takes committed runs
instead, each only where its settings are a row's (refused, with the difference, otherwise; a
refusal is kept in ``OUT/refused.json`` so that the tables say so). Then ``OUT/results.json``
and ``OUT/RESULTS.md`` are written from every run under ``OUT``; a row without a run is "not
run". ``--ray [ADDRESS]`` runs each MPPI row's episodes on Ray workers
(:mod:`mppi_gym.cluster`), into the same run files with the same results. ``--quick`` is a
smoke check: 2 episodes, K 16 and 30-step episodes per row, written to ``--out`` or a new
temporary folder, never to the committed runs.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from mppi_gym.cluster.options import add_ray_arguments, cluster_options
from mppi_gym.cluster.ray_backend import ClusterError
from mppi_gym.reports.report import check_output_path, write_json

__all__ = ["DEFAULT_OUT", "add_reproduce_command", "cmd_reproduce"]

DEFAULT_OUT = Path(__file__).resolve().parents[2] / "benchmarks" / "paper"
HEADER_COMMAND = "mppi-gym reproduce"


def _options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--only", default=None, metavar="LIST",
                   help="comma list of rows (keys, e.g. 1_point_nav) or experiments (e.g. 5)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help=f"where runs/, results.json and RESULTS.md go (default {DEFAULT_OUT}; "
                        "with --quick a new temporary folder)")
    p.add_argument("--quick", action="store_true",
                   help="smoke check: 2 episodes, K 16, 30-step episodes per row")
    p.add_argument("--force", action="store_true",
                   help="make (or import) a row's run even where a valid one is there")
    p.add_argument("--import", dest="imports", action="append", default=[], metavar="PATH",
                   help="take the run(s) in PATH (mppi-gym run --json, panda_tables.py, "
                        "fabrics_eval.py) as rows' runs; nothing is run")
    p.add_argument("--report", action="store_true",
                   help="only write results.json and RESULTS.md from the runs there")
    p.add_argument("--dry-run", action="store_true",
                   help="say what each row would do (keep, run, skip) and write nothing")
    add_ray_arguments(p)


def add_reproduce_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``reproduce`` to the CLI's subparsers; the CLI adds ``--engine`` and ``--samples``
    (K for every MPPI row instead of the row's, in ``<row>_<engine>_k<K>.json``) from the
    shared options (:mod:`mppi_gym.cli_args`)."""
    p = subparsers.add_parser(
        "reproduce", help="run the paper's experiments and write their tables",
        description="Run every experiment of the paper that has a task (resumable), or "
                    "import committed runs, and write the tables: paper and ours side by side.",
        epilog="examples:\n" + __doc__.split("\n\n")[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    _options(p)
    p.set_defaults(func=cmd_reproduce)
    return p


def _fail(message: str) -> NoReturn:
    raise SystemExit(f"error: {message}")


def _out_dir(args: argparse.Namespace) -> Path:
    if args.quick:
        if args.out is None:
            return Path(tempfile.mkdtemp(prefix="mppi_gym_reproduce_quick_"))
        if args.out.resolve() == DEFAULT_OUT.resolve():
            _fail(f"--quick never writes to {DEFAULT_OUT} (the committed runs); give another "
                  "--out or none")
    out = args.out or DEFAULT_OUT
    try:
        check_output_path(out / "results.json")
    except ValueError as err:
        _fail(f"--out {out}: {err}")
    return out


class Refusals:
    """``OUT/refused.json``: the committed runs an import refused, one entry per (file, run)."""

    def __init__(self, out: Path) -> None:
        from mppi_gym.paper.runs import load_json

        self.path = out / "refused.json"
        self.entries: list[dict[str, Any]] = (
            list(load_json(self.path).get("refused", [])) if self.path.exists() else [])

    def add(self, entry: dict[str, Any]) -> None:
        self.entries = [e for e in self.entries
                        if (e["source"], e.get("index")) != (entry["source"], entry["index"])]
        self.entries.append(entry)

    def clear(self, source: str) -> None:
        self.entries = [e for e in self.entries if e["source"] != source]

    def save(self) -> None:
        if self.entries or self.path.exists():
            entries = sorted(self.entries, key=lambda e: (e["row"], e["source"],
                                                         e.get("index") or 0))
            write_json(self.path, {"refused": entries})


def _imports(args: argparse.Namespace, rows: Sequence[Any], out: Path,
             refusals: Refusals) -> list[str]:
    from mppi_gym.paper.runs import ImportRefused, display_path, import_file

    errors = []
    for path in args.imports:
        try:
            written = import_file(path, out, rows if args.only else None, args.samples,
                                  args.force, refusals.add, write=not args.dry_run)
        except ImportRefused as err:
            errors.append(f"error: cannot import {err}")
            continue
        except ValueError as err:  # not there, not JSON
            errors.append(f"error: {err}")
            continue
        refusals.clear(display_path(path))
        verb = "would import" if args.dry_run else "imported"
        for target in written:
            print(f"{verb} {display_path(path)} -> {display_path(target)}", file=sys.stderr)
    return errors


def _run(args: argparse.Namespace, rows: Sequence[Any], engine: str, out: Path,
         cluster: Any = None) -> None:
    from mppi_gym.paper.execute import fabrics_available, run_row
    from mppi_gym.paper.runs import existing_run, resolve_settings, run_path

    command = "mppi-gym " + shlex.join(args.argv)
    no_fabrics = fabrics_available() if any(r.agent == "fabrics" for r in rows) else None
    for row in rows:
        s = resolve_settings(row, engine, args.samples, args.quick)
        _, reasons = existing_run(out, s)
        where = run_path(out, s)
        if not reasons and not args.force:
            print(f"{row.key} ({s.describe()}): kept {where}", file=sys.stderr)
            continue
        if row.agent == "fabrics" and no_fabrics:
            print(f"{row.key}: not run, {no_fabrics}", file=sys.stderr)
            continue
        why = "forced" if not reasons else "; ".join(reasons)
        print(f"{row.key} ({s.describe()}): {'would run' if args.dry_run else 'running'} "
              f"({why})", file=sys.stderr, flush=True)
        if not args.dry_run:
            run_row(s, out, command, echo=lambda line: print(line, file=sys.stderr, flush=True),
                    cluster=cluster)


def _join(options: Any, engine: str) -> Any:
    """A connected cluster (GPU workers for a GPU engine); ``error: ...`` where it cannot."""
    from mppi_gym.cluster.ray_backend import Cluster

    try:
        return Cluster(options, gpu=engine in ("warp", "mjx")).__enter__()
    except ClusterError as err:
        _fail(str(err))


def write_tables(out: Path, refused: Sequence[dict[str, Any]] = (),
                 quick: bool = False) -> dict[str, Any]:
    """``OUT/results.json`` and ``OUT/RESULTS.md`` from every run under ``out`` (``quick``:
    checked against the rows' ``--quick`` settings)."""
    from mppi_gym.paper.results import collect, markdown, public

    results = collect(out, refused, quick)
    write_json(out / "results.json", {"command": HEADER_COMMAND, **public(results)})
    (out / "RESULTS.md").write_text(markdown(results, HEADER_COMMAND))
    return results


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Import or run the selected rows, then write the tables; 0 when all went, 2 when an
    import was refused (the tables are still written), 130 after Ctrl-C (likewise)."""
    from mppi_gym.engines import engine_class, resolve_engine
    from mppi_gym.paper.rows import find_rows

    if args.report and (args.imports or args.force):
        _fail("--report writes the tables only; it takes no --import or --force")
    ray_options = cluster_options(args)  # a --ray-* option without --ray fails here
    if ray_options is not None and (args.report or args.imports or args.dry_run):
        _fail("--ray runs rows on Ray workers; --report, --import and --dry-run run none")
    if args.samples is not None and args.samples < 1:
        _fail(f"--samples must be >= 1, got {args.samples}")
    try:
        rows = find_rows(args.only)
        engine = resolve_engine(args.engine)
    except ValueError as err:
        _fail(str(err))
    runs = not (args.report or args.imports)
    if runs and any(r.agent == "mppi" for r in rows):
        try:
            engine_class(engine)  # the engine's packages are installed
        except ImportError as err:
            _fail(str(err))
    out = _out_dir(args)
    refusals = Refusals(out)
    errors: list[str] = []
    code = 0
    cluster: Any = None
    try:
        if args.imports:
            errors = _imports(args, rows, out, refusals)
        elif runs:
            if ray_options is not None:  # joined once: its workers serve row after row
                cluster = _join(ray_options, engine)
            _run(args, rows, engine, out, cluster)
    except KeyboardInterrupt:
        print("\ninterrupted: the finished runs are kept", file=sys.stderr)
        code = 130
    except ClusterError as err:  # e.g. an episode that kept killing its workers
        print(f"error: {err}", file=sys.stderr)
        code = 2
    finally:
        if cluster is not None:
            cluster.__exit__(None, None, None)
    if args.dry_run:
        for line in errors:
            print(line, file=sys.stderr)
        return code or (2 if errors else 0)
    refusals.save()
    results = write_tables(out, refusals.entries, args.quick)
    lines = [ln for e in results["experiments"] for r in e["rows"] for ln in r["lines"]]
    done = sum(ln["status"] == "run" for ln in lines)
    print(f"wrote {out / 'RESULTS.md'} and results.json: {done} of {len(lines)} row lines "
          "run", file=sys.stderr)
    for line in errors:
        print(line, file=sys.stderr)
    return code or (2 if errors else 0)
