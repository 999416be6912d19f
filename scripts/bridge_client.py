"""The bridge's reference client: drive a Gymnasium world with MPPI served by `mppi-gym serve`.

    mppi-gym serve mppi_gym/PointNav-v0 --bind tcp://127.0.0.1:5555 &
    python scripts/bridge_client.py --connect tcp://127.0.0.1:5555 --realtime --duration 30
    python scripts/bridge_client.py --connect tcp://127.0.0.1:5555 --episodes 3   # step by step

The world is the one the server names in its hello (id and options). With --realtime it steps
in wall-clock time and plays the newest plan by time (mppi_gym.realtime.RealtimeLoop with a
RemotePlanner), braking when the server goes quiet; without, every step waits for its reply
(RemoteAgent; a reply that does not come in --timeout gives the brake).

Exit status: 0 done; 1 the server did not answer its hello within --wait, or sent an error
reply (one line `error: ...` on stderr: the command line was fine, the run was not); 2 a bad
command line (argparse's status, kept for that alone).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import gymnasium as gym

import mppi_gym  # noqa: F401  (registers the ids)
from mppi_gym.evaluation import run_episodes, summarize
from mppi_gym.realtime import RealtimeLoop, RealtimeSettings, summarize_realtime
from mppi_gym.realtime.client import BridgeClient, BridgeTimeout, RemoteAgent, RemotePlanner
from mppi_gym.realtime.commands import realtime_table
from mppi_gym.realtime.schema import BridgeError


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--connect", default="tcp://127.0.0.1:5555", metavar="ADDR")
    parser.add_argument("--timeout", type=float, default=0.5,
                        help="seconds a request waits for its reply")
    parser.add_argument("--wait", type=float, default=10.0,
                        help="seconds to wait for the server's hello (one still warming up "
                             "may need a minute)")
    parser.add_argument("--realtime", action="store_true")
    parser.add_argument("--rate", type=float, default=None, help="planner rate [Hz]")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None, help="seconds (--realtime)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if not args.wait > 0:
        parser.error(f"--wait must be positive seconds, got {args.wait}")
    try:
        client = BridgeClient(args.connect, timeout_s=args.timeout)
    except ValueError as err:  # a bad --connect or --timeout
        parser.error(str(err))
    try:
        return _run(client, args)
    except BridgeTimeout:
        print(f"error: no reply from {args.connect} within {args.wait:g} s: is `mppi-gym "
              "serve` running there? (one still starting: a longer --wait)", file=sys.stderr)
        return 1
    except BridgeError as err:
        print(f"error: {args.connect} answered {err}", file=sys.stderr)
        return 1
    finally:
        client.close()


def _run(client: BridgeClient, args: argparse.Namespace) -> int:
    info = client.hello(timeout_s=args.wait)
    print(f"connected to {args.connect}: {info.env_id} {info.env_kwargs or ''} "
          f"({info.task}, K={info.num_samples}, T={info.horizon}, dt {info.dt:g} s)")
    env = gym.make(info.env_id, **info.env_kwargs)
    try:
        if args.realtime:
            loop = RealtimeLoop(env, RemotePlanner(client, info),
                                RealtimeSettings(rate_hz=args.rate))
            records = loop.run(episodes=None if args.duration else args.episodes,
                               seed=args.seed, duration_s=args.duration)
            print(realtime_table(summarize_realtime(records)))
        else:
            agent = RemoteAgent(client, info)
            results = run_episodes(env, agent, args.episodes, args.seed)
            summary = summarize(results)
            print(json.dumps({"successes": summary["successes"],
                              "episodes": summary["episodes"],
                              "round_trip_ms": summary["act_ms"],
                              "timeouts": agent.timeouts}, indent=2))
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
