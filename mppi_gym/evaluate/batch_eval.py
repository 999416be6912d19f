"""``--batch-episodes E`` of ``mppi-gym eval`` and ``compare``: a sampling planner plans E
worlds' episodes in one engine call per step (:func:`mppi_gym.evaluation.run_episodes_batched`),
each seed's record the same as with one world."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from mppi_gym.evaluate.trace import EpisodeTrace, TraceRecorder
from mppi_gym.settings.arguments import positive_int

__all__ = ["add_batch_argument", "check_batch_options", "run_agent"]


def add_batch_argument(p: argparse.ArgumentParser) -> None:
    """``--batch-episodes E`` (default 1)."""
    p.add_argument("--batch-episodes", type=positive_int, default=1, metavar="E",
                   help="a sampling planner plans E episodes (E worlds in lockstep) in one "
                        "engine call per step (engines mujoco and warp); on mujoco each seed's "
                        "result as with 1 (default 1)")


def check_batch_options(args: argparse.Namespace, ray: bool) -> None:
    """``SystemExit("error: ...")`` for what cannot run with ``--batch-episodes E > 1``: an
    agent that is no sampling planner, ``--video`` (which records one world) and ``--ray``
    (whose workers run one episode at a time)."""
    from mppi_gym.evaluate.loading import PLANNER_KINDS

    batch = args.batch_episodes
    if batch <= 1:
        return
    if ray:
        raise SystemExit(f"error: --batch-episodes {batch} plans episodes together in this "
                         "process; --ray runs them one by one on its workers: pass one of "
                         "the two")
    others = [s.text for s in args.agents if s.planner is None]
    if others:
        raise SystemExit(f"error: --batch-episodes {batch} plans several episodes in one call "
                         f"of a sampling planner ({', '.join(PLANNER_KINDS)}, or MODULE:CLASS); "
                         f"not one: {', '.join(map(repr, others))}; run those with "
                         "--batch-episodes 1")
    if args.video:
        raise SystemExit(f"error: --video records the episodes of one world; with "
                         f"--batch-episodes {batch} the episodes run on {batch} worlds: use "
                         "--batch-episodes 1 for videos")


def run_agent(args: argparse.Namespace, env: Any, policy: Any, recorder: TraceRecorder,
              traces: list[EpisodeTrace], done: Callable[[int, Any], None],
              make_world: Callable[[], Any]) -> None:
    """Episodes ``args.seed ..`` of ``args.episodes``: on ``env`` with ``recorder`` (whose
    traces are ``traces``), or with ``--batch-episodes E > 1`` on E worlds made by
    ``make_world``, one :class:`TraceRecorder` each, the episode's trace appended to ``traces``
    before ``done(i, result)`` (in seed order): ``traces[i]`` is seed i's either way."""
    from mppi_gym.evaluation import run_episodes, run_episodes_batched

    if args.batch_episodes <= 1:
        run_episodes(env, policy, args.episodes, args.seed, progress=done, recorder=recorder)
        return
    recorders = [TraceRecorder() for _ in range(args.batch_episodes)]

    def progress(i: int, result: Any) -> None:
        traces.append(next(t for r in recorders for t in r.traces if t.seed == result.seed))
        done(i, result)

    run_episodes_batched(make_world, policy, range(args.seed, args.seed + args.episodes),
                         progress=progress, recorders=recorders)
