#!/usr/bin/env python
"""Every sampling planner on every task (CPU, mujoco, each task's K and T, seeds 9000-9009),
then benchmarks/planners/RESULTS.md; resumable: a cell whose report is complete is not run again.

    python scripts/planner_sweep.py                        # the whole sweep, then the table
    python scripts/planner_sweep.py --tasks PointNav --planners mppi,ps
    python scripts/planner_sweep.py --report               # only rewrite RESULTS.md
    python scripts/planner_sweep.py --dry-run              # print the eval commands
    python scripts/planner_sweep.py --tasks PandaPush --engine warp --samples 1024 \
        --out benchmarks/planners/device                   # the device's cells

Each cell is one ``mppi-gym eval`` in a process of its own; see
:mod:`mppi_gym.evaluate.planner_table` for the cells and
:mod:`mppi_gym.evaluate.planner_results` for the table.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from mppi_gym.evaluate.planner_results import write_results
from mppi_gym.evaluate.planner_table import (
    FIRST_SEED,
    NUM_SEEDS,
    eval_argv,
    run_dir,
    run_sweep,
    sweep_cells,
)
from mppi_gym.planners import PLANNERS

ROOT = Path(__file__).resolve().parents[1] / "benchmarks" / "planners"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT, help="default: benchmarks/planners")
    parser.add_argument("--planners", default=",".join(PLANNERS),
                        help=f"comma list of {', '.join(PLANNERS)} (default: all)")
    parser.add_argument("--tasks", default="",
                        help="comma list of cell keys (PointNav, OmniPushBox_B, ...); "
                             "default: all")
    parser.add_argument("--seed", type=int, default=FIRST_SEED)
    parser.add_argument("--episodes", type=int, default=NUM_SEEDS)
    parser.add_argument("--engine", default=None,
                        help="the engine of every cell (default mujoco; the device sweep: warp)")
    parser.add_argument("--samples", type=int, default=None,
                        help="K of every cell (default: each task's own)")
    parser.add_argument("--batch-episodes", type=int, default=1, metavar="E",
                        help="episodes per engine call (eval --batch-episodes)")
    parser.add_argument("--report", action="store_true", help="only rewrite RESULTS.md")
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run none")
    args = parser.parse_args(argv)
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    unknown = sorted(set(planners) - set(PLANNERS))
    if unknown:
        parser.error(f"unknown planners {unknown}; choose from {', '.join(PLANNERS)}")
    cells = sweep_cells(tuple(planners))
    if args.tasks:
        keys = {t.strip() for t in args.tasks.split(",") if t.strip()}
        missing = sorted(keys - {c.key for c in cells})
        if missing:
            parser.error(f"unknown tasks {missing}; choose from "
                         f"{', '.join(c.key for c in cells)}")
        cells = [c for c in cells if c.key in keys]
    extra = ([] if args.engine is None else ["--engine", args.engine]) + (
        [] if args.samples is None else ["--samples", str(args.samples)]) + (
        [] if args.batch_episodes == 1 else ["--batch-episodes", str(args.batch_episodes)])
    command = "python scripts/planner_sweep.py " + shlex.join(sys.argv[1:] if argv is None
                                                              else argv)
    if args.dry_run:
        for cell in cells:
            for planner in cell.planners:
                out = run_dir(args.out, cell, planner)
                print("mppi-gym " + shlex.join(eval_argv(cell, planner, out, seed=args.seed,
                                                         episodes=args.episodes, extra=extra)))
        return 0
    failed = []
    if not args.report:
        made = run_sweep(args.out, cells, seed=args.seed, episodes=args.episodes, extra=extra,
                         log=lambda line: print(line, file=sys.stderr, flush=True))
        failed = [f"{cell.key} {planner}" for cell, planner, code in made if code != 0]
    path = write_results(args.out, sweep_cells(tuple(planners)), command.strip())
    print(f"wrote {path}", file=sys.stderr)
    if failed:
        print(f"{len(failed)} cells failed: {', '.join(failed)}; run again to retry them",
              file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
