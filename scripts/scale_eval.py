#!/usr/bin/env python
"""Episodes per minute of ``mppi-gym eval`` on PointNav: sequential, and on Ray workers.

    python scripts/scale_eval.py                       # 40 episodes, writes the JSON below
    python scripts/scale_eval.py --episodes 2 --samples 32 --json /tmp/scale.json  # smoke

Runs the same ``mppi-gym eval`` (MPPI, mujoco engine, seeds 0, 1, ...) three ways in this
process: sequentially (the engine's threads: every core), with ``--ray`` and 1 worker, and
with ``--ray`` and 2 workers of 1 core each; Ray starts once, before anything else (its start
is reported on its own, not in the sweeps). Each time is the command's wall time, so the
workers' start, build and JIT compilation count against them. Every Ray run's episodes must be
the sequential run's (``episode_differences``): the script says which differ and exits 1.
A Ray run also gets its steady rate: episodes per minute between the arrival of the W-th
result (W workers, each started, built and compiled) and the last, from the report's
``cluster.arrivals_s``, what a sweep long enough to hide the start approaches.
Writes date, machine, versions (Ray's too), the command, each run's wall time, episodes per
minute and its ratio to the sequential run to ``--json`` (default
``benchmarks/scale/pointnav_cpu.json``). Measure on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import os
import shlex
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mppi_gym.cli import main as mppi_gym_main
from mppi_gym.evaluation import episode_differences
from mppi_gym.reports.provenance import package_versions
from mppi_gym.reports.report import output_path, write_report
from mppi_gym.settings.arguments import positive_int

ROOT = Path(__file__).resolve().parents[1]
ENV = "mppi_gym/PointNav-v0"
# (name, extra eval arguments): the sequential run first, the reference of the others.
RUNS: tuple[tuple[str, list[str]], ...] = (
    ("sequential", []),
    ("ray_1_worker", ["--ray", "--ray-workers", "1", "--ray-cores", "1"]),
    ("ray_2_workers", ["--ray", "--ray-workers", "2", "--ray-cores", "1"]))


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=positive_int, default=40)
    p.add_argument("--samples", type=positive_int, default=None,
                   help="K (default: the task's)")
    p.add_argument("--json", type=output_path,
                   default=ROOT / "benchmarks" / "scale" / "pointnav_cpu.json")
    return p.parse_args(argv)


def timed_eval(argv: list[str]) -> tuple[float, dict[str, Any]]:
    """``mppi-gym eval argv``'s wall time and report; SystemExit where it failed."""
    start = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):  # its --json summaries: in the report
        code = mppi_gym_main(argv)
    wall = time.perf_counter() - start
    if code != 0:
        raise SystemExit(f"error: mppi-gym {shlex.join(argv)} exited with {code}")
    out = Path(argv[argv.index("--out") + 1])
    return wall, json.loads((out / "episodes.json").read_text())


def steady_rate(cluster: dict[str, Any] | None) -> float | None:
    """Episodes per minute from the W-th arrival to the last (W workers); None without a
    cluster or with no more arrivals than workers."""
    if not cluster:
        return None
    arrivals, workers = sorted(cluster.get("arrivals_s") or []), int(cluster["workers"])
    if len(arrivals) <= workers or arrivals[-1] <= arrivals[workers - 1]:
        return None
    return 60.0 * (len(arrivals) - workers) / (arrivals[-1] - arrivals[workers - 1])


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    import ray  # the ray extra: pip install 'mppi-gym[ray]'

    start = time.perf_counter()  # before JAX runs here: Ray forks its processes first
    ray.init(include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    ray_start_s = time.perf_counter() - start
    base = ["eval", ENV, "--agent", "mppi", "--engine", "mujoco", "--seed", "0",
            "--episodes", str(args.episodes), "--json",
            *(["--samples", str(args.samples)] if args.samples else [])]
    runs: list[dict[str, Any]] = []
    failures: list[str] = []
    try:
        with tempfile.TemporaryDirectory(prefix="scale_eval_") as tmp:
            reference: list[dict[str, Any]] = []
            for name, extra in RUNS:
                cmd = [*base, "--out", str(Path(tmp) / name), *extra]
                print(f"{name}: mppi-gym {shlex.join(cmd)}", file=sys.stderr, flush=True)
                wall, report = timed_eval(cmd)
                episodes = report["episodes"]
                reference = reference or episodes
                diffs = episode_differences(reference, episodes)
                failures += [f"{name}: {d}" for d in diffs]
                runs.append({
                    "name": name, "argv": extra, "wall_s": wall,
                    "episodes": len(episodes),
                    "episodes_per_minute": 60.0 * len(episodes) / wall,
                    "successes": sum(bool(e["is_success"]) for e in episodes),
                    "identical_to_sequential": not diffs,
                    "cluster": report.get("cluster"),
                    # mujoco's rollout threads: every core here, a worker's cores there
                    "planner_threads": (report["cluster"]["cores_per_worker"]
                                        if report.get("cluster") else os.cpu_count()),
                    "settings": report["agents"][0]["settings"]})
    finally:
        ray.shutdown()
    for run in runs:
        run["ratio_to_sequential"] = run["episodes_per_minute"] / runs[0]["episodes_per_minute"]
        run["steady_episodes_per_minute"] = steady_rate(run["cluster"])
        steady = run["steady_episodes_per_minute"]
        print(f"{run['name']}: {run['episodes_per_minute']:.1f} episodes/min "
              f"(x{run['ratio_to_sequential']:.2f}), {run['wall_s']:.1f} s"
              + ("" if steady is None else f", steady {steady:.1f} episodes/min"),
              file=sys.stderr)
    write_report(args.json, {
        "env_id": ENV, "episodes": args.episodes, "samples": args.samples,
        "ray_start_s": ray_start_s, "ray_version": package_versions(("ray",))["ray"],
        "identical": not failures, "differences": failures, "runs": runs},
        "python scripts/scale_eval.py " + shlex.join(sys.argv[1:] if argv is None else argv))
    print(f"wrote {args.json}", file=sys.stderr)
    for line in failures:
        print(f"differs: {line}", file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
