"""What the bridge adds to act: the same observations planned on directly and through
`mppi-gym serve` (a separate process, loopback TCP), in alternating blocks.

    python scripts/bridge_latency.py mppi_gym/PointNav-v0 --samples 256 --steps 300 \
        --json benchmarks/cpu/bridge_latency_point_nav.json

The observations come from episodes of the direct agent (seeds 0, 1, ...). Each block replays
all of them from a reset warm start, so the direct agent and the server's (same settings, same
seed) see the same inputs and must return the same actions, bit for bit (counted). Overhead:
median round trip minus median direct act, and per request round trip minus the server's own
act time (plan_time_s).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shlex
import socket
import subprocess
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np

import mppi_gym  # noqa: F401  (registers the ids)
from mppi_gym.agents import MPPIAgent
from mppi_gym.realtime.client import BridgeClient
from mppi_gym.realtime.stats import percentiles_ms
from mppi_gym.reports.report import write_report


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("id")
    parser.add_argument("--samples", type=int, default=None)
    parser.add_argument("--engine", default="mujoco")
    parser.add_argument("--steps", type=int, default=300, help="observations per block")
    parser.add_argument("--blocks", type=int, default=2, help="direct/bridge block pairs")
    parser.add_argument("--nthread", type=int, default=None,
                        help="the mujoco engine's threads (default: one per CPU core)")
    parser.add_argument("--json", required=True)
    args = parser.parse_args()

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    serve = [sys.executable, "-m", "mppi_gym.cli", "serve", args.id, "--engine", args.engine,
             "--bind", address] + (["--samples", str(args.samples)] if args.samples else [])
    if args.nthread:
        serve += ["--engine-option", f"nthread={args.nthread}"]
    server = subprocess.Popen(serve)
    env = gym.make(args.id)
    task = env.unwrapped.task  # type: ignore[attr-defined]
    config = task.mppi if args.samples is None else dataclasses.replace(
        task.mppi, num_samples=args.samples)
    settings = task.planner.engine(args.engine)
    if args.nthread:
        settings = dataclasses.replace(settings, nthread=args.nthread)
    agent = MPPIAgent(task, config, engine=args.engine, settings=settings)

    # the observations (and where episodes start) from the direct agent's own episodes
    observations: list[np.ndarray] = []
    starts: list[bool] = []
    seed = 0
    while len(observations) < args.steps:
        obs, _ = env.reset(seed=seed)
        agent.reset()
        done, first = False, True
        while not done and len(observations) < args.steps:
            observations.append(obs)
            starts.append(first)
            first = False
            obs, _, terminated, truncated, _ = env.step(agent.act(obs))
            done = terminated or truncated
        seed += 1
    env.close()

    def direct_block() -> tuple[list[float], list[np.ndarray]]:
        times, actions = [], []
        for obs, start in zip(observations, starts, strict=True):
            if start:
                agent.reset()
            t = time.perf_counter()
            actions.append(agent.act(obs))
            times.append(time.perf_counter() - t)
        return times, actions

    def bridge_block(client: BridgeClient) -> tuple[list[float], list[float], list[float],
                                                    list[np.ndarray]]:
        rtt, server_act, server_s, actions = [], [], [], []
        for obs, start in zip(observations, starts, strict=True):
            t = time.perf_counter()
            plan = client.plan(obs, t, reset=start)
            rtt.append(time.perf_counter() - t)
            server_act.append(plan.diagnostics["plan_time_s"])
            server_s.append(plan.diagnostics["server_s"])
            actions.append(plan.action.astype(np.float32))
        return rtt, server_act, server_s, actions

    blocks: list[dict[str, Any]] = []
    try:
        with BridgeClient(address, timeout_s=10.0) as client:
            client.hello(timeout_s=300.0)
            for b in range(args.blocks):
                d_times, d_actions = direct_block()
                rtt, s_act, s_total, b_actions = bridge_block(client)
                equal = sum(np.array_equal(x, y) for x, y in zip(d_actions, b_actions,
                                                                 strict=True))
                blocks.append({
                    "block": b, "direct_act_ms": percentiles_ms(d_times),
                    "bridge_round_trip_ms": percentiles_ms(rtt),
                    "server_act_ms": percentiles_ms(s_act),
                    "server_total_ms": percentiles_ms(s_total),
                    "round_trip_minus_server_act_ms": percentiles_ms(
                        np.subtract(rtt, s_act).tolist()),
                    "median_overhead_ms": 1e3 * (np.median(rtt) - np.median(d_times)),
                    "equal_actions": int(equal), "requests": len(rtt)})
                row = blocks[-1]
                print(f"block {b}: direct {row['direct_act_ms']['median']:.2f} ms, bridge "
                      f"{row['bridge_round_trip_ms']['median']:.2f} ms, round trip - server act "
                      f"{row['round_trip_minus_server_act_ms']['median']:.2f} ms, equal actions "
                      f"{equal}/{len(rtt)}", file=sys.stderr)
    finally:
        server.terminate()
        server.wait(timeout=60)
        agent.close()
    payload = {
        "env_id": args.id, "engine": args.engine, "num_samples": config.num_samples,
        "horizon": config.horizon, "observations": len(observations), "transport": address,
        "load_average_end": list(os.getloadavg()), "blocks": blocks,
        "median_overhead_ms": float(np.median([b["median_overhead_ms"] for b in blocks])),
        "note": "round trip = client.plan (encode, send, server decode + act + encode, "
                "receive, decode); direct = agent.act in this process; same observations",
    }
    write_report(args.json, payload, "python " + " ".join(shlex.quote(a) for a in sys.argv))
    print(f"median overhead {payload['median_overhead_ms']:.2f} ms; wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
