#!/usr/bin/env python
"""How close each engine's memory estimate is to what building and running it takes.

    python scripts/memory_estimate.py --env mppi_gym/PandaPush-v0 --engines warp,mjx \
        --ks 1024,4096 --json estimate.json

For each engine and K: ``Engine.memory_estimate()`` against the drop in free device memory
(Warp's ``free_memory``, JAX's ``memory_stats``) or the rise in host RSS (mujoco) after the
engine is built and has run one rollout. Run it on the machine whose memory you care about.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys

import numpy as np

from mppi_gym.engines import State, make_engine
from mppi_gym.envs.registry import make_task
from mppi_gym.reports.provenance import machine_info


def free_bytes(engine: str) -> float:
    if engine == "warp":
        import warp as wp

        return float(wp.get_device().free_memory)
    if engine == "mjx":
        import jax

        stats = jax.devices()[0].memory_stats() or {}
        return float(stats.get("bytes_limit", 0) - stats.get("bytes_in_use", 0))
    return -1024.0 * resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # peak RSS, negated


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="mppi_gym/PandaPush-v0")
    p.add_argument("--engines", default="warp")
    p.add_argument("--ks", default="1024,4096")
    p.add_argument("--json", required=True)
    args = p.parse_args(argv)
    task = make_task(args.env)
    model = task.planner_spec().compile()
    rows = []
    for name in args.engines.split(","):
        for k in map(int, args.ks.split(",")):
            before = free_bytes(name)
            engine = make_engine(name, [model], k, task.mppi.horizon, task.substeps,
                                 task.planner.engine(name))
            engine.rollout(State(model.qpos0.copy(), np.zeros(model.nv)),
                           np.zeros((k, task.mppi.horizon, model.nu)))
            used = before - free_bytes(name)
            rows.append({"engine": name, "k": k, "estimate_mib": engine.memory_estimate() / 2**20,
                         "measured_mib": used / 2**20})
            print(f"{name:6s} K {k:5d}: estimate {rows[-1]['estimate_mib']:9.1f} MiB, "
                  f"measured {rows[-1]['measured_mib']:9.1f} MiB", flush=True)
            engine.close()
            del engine
    with open(args.json, "w") as f:
        json.dump({"command": " ".join(sys.argv), "env": args.env, "machine": machine_info(),
                   "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
