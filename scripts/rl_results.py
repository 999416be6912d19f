#!/usr/bin/env python
"""benchmarks/rl/RESULTS.md and results.json: MPPI and the RL baselines, task by task.

    python scripts/rl_results.py benchmarks/rl

Reads the compare runs (``DIR/<task>/episodes.json``), the RL agents' training reports and
every training attempt under ``DIR/runs``, and runs nothing itself; what it reads and how it
lays the tables out is :mod:`mppi_gym.evaluate.rl_results`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mppi_gym.evaluate.rl_results import write_rl_results


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", type=Path)
    args = p.parse_args(argv)
    write_rl_results(args.root)
    print(f"wrote {args.root / 'RESULTS.md'} and results.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
