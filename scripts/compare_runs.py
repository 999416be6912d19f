#!/usr/bin/env python
"""Whether two ``mppi-gym run --json`` reports hold the same per-episode results.

    python scripts/compare_runs.py benchmarks/point_nav_cpu.json run.json

Act times are ignored (they are measurements); every other per-episode entry must agree to a
relative 1e-9. Exits 0 when they do, 1 with the differences otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys

from mppi_gym.evaluation import episode_differences


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("reference")
    p.add_argument("run")
    p.add_argument("--rtol", type=float, default=1e-9)
    args = p.parse_args(argv)
    with open(args.reference) as f:
        reference = json.load(f)["episodes"]
    with open(args.run) as f:
        run = json.load(f)["episodes"]
    differences = episode_differences(reference, run, rtol=args.rtol)
    for line in differences:
        print(line)
    print(f"{len(reference)} episodes: "
          f"{'the same results' if not differences else f'{len(differences)} differences'}")
    return 1 if differences else 0


if __name__ == "__main__":
    sys.exit(main())
