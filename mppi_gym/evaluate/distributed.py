"""``mppi-gym eval`` and ``compare`` with ``--ray``: the same episodes on Ray workers.

The command builds its world and agents here first, as without ``--ray`` (so every mistake is
found before the first episode, and the report records the same settings); then each worker
builds them once from an :class:`EvalWorkload` (the command's options, picklable) and runs
the episodes :class:`~mppi_gym.cluster.ray_backend.Cluster` hands it. Every episode records a
trace (:class:`~mppi_gym.evaluate.trace.TraceRecorder`) on its worker, which comes back with
its result; the first ``--video`` episodes of each agent are written by their worker into
``OUT/videos`` (a folder the workers must see: this machine, or a shared file system).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import uuid
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mppi_gym.cluster.options import ClusterOptions
from mppi_gym.cluster.ray_backend import Cluster, ClusterError, Episode, Finished
from mppi_gym.evaluate.loading import AgentOptions, AgentSpec
from mppi_gym.evaluate.trace import EpisodeTrace, TraceRecorder

__all__ = ["EvalWorkload", "VideoOpener", "open_cluster", "run_on_cluster",
           "sweep_agents", "with_threads"]

GPU_ENGINES = ("warp", "mjx")


def with_threads(options: AgentOptions, cores: int) -> AgentOptions:
    """``options`` with the mujoco engine's threads set to the worker's ``cores`` (unless they
    name ``nthread`` themselves); unchanged for another engine, which has no such field. The
    thread count changes no result: each rollout runs on one thread, whichever."""
    from mppi_gym.engines import resolve_engine

    if resolve_engine(options.engine) != "mujoco" or any(
            item.partition("=")[0].strip() == "nthread" for item in options.engine_options):
        return options
    return dataclasses.replace(options,
                               engine_options=(*options.engine_options, f"nthread={cores}"))


@dataclasses.dataclass(frozen=True)
class VideoOpener:
    """``seed -> Mp4Writer`` for ``folder/LABEL_seedS.mp4`` (picklable, unlike a closure)."""

    folder: str
    label: str
    fps: float

    def __call__(self, seed: int) -> Any:
        from mppi_gym.evaluate.commands import safe_label
        from mppi_gym.evaluate.video import Mp4Writer

        return Mp4Writer(Path(self.folder) / f"{safe_label(self.label)}_seed{seed}.mp4",
                         self.fps)


@dataclasses.dataclass(frozen=True)
class EvalWorkload:
    """What a worker builds for ``eval`` / ``compare``: the world of ``env_id`` (with the
    ``--planner-option`` items over its task's planner settings) and one agent per spec.

    Attributes:
        key: names this build (a worker builds again only for another key).
        video: the first this many episodes of each agent are filmed into ``videos`` (an
            absolute folder) at ``fps``.
    """

    key: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    seed: int
    planner_options: tuple[str, ...]
    specs: tuple[AgentSpec, ...]
    options: AgentOptions
    video: int = 0
    videos: str = ""
    fps: float = 30.0

    def build(self, cores: int) -> tuple[Any, list[Any]]:
        """The world (reset once with the seed, as the command's) and the agents' policies."""
        from mppi_gym.envs.builder import make_world
        from mppi_gym.evaluate.loading import load_agent
        from mppi_gym.settings import replace_from_strings

        env = make_world(self.env_id, env_kwargs=dict(self.env_kwargs), seed=self.seed)
        task = env.unwrapped.task  # type: ignore[attr-defined]
        task.planner = replace_from_strings(task.planner, list(self.planner_options))
        options = with_threads(self.options, cores)
        return env, [load_agent(spec, env, options).policy for spec in self.specs]

    def recorder(self, episode: Episode) -> TraceRecorder:
        """A recorder of this one episode, filming it when it is among the first ``video``."""
        from mppi_gym.evaluate.video import render_frame

        label = self.specs[episode.agent].label
        return TraceRecorder(1 if episode.index < self.video else 0,
                             VideoOpener(self.videos, label, self.fps), render_frame)


def open_cluster(options: ClusterOptions, args: argparse.Namespace) -> Cluster:
    """A connected :class:`Cluster` for the command's agents (GPU workers where a planner
    plans on a GPU engine), its workers starting with this process's ``MUJOCO_GL`` choice;
    ``error: ...`` (SystemExit) for Ray missing, an address that does not answer or a cluster
    too small."""
    from mppi_gym.engines import resolve_engine
    from mppi_gym.evaluate.loading import PLANNER_KINDS

    gpu = (any(spec.kind in PLANNER_KINDS for spec in args.agents)
           and resolve_engine(args.engine) in GPU_ENGINES)
    if args.video:  # the workers' MuJoCo reads MUJOCO_GL when it is imported: choose it now
        from mppi_gym.evaluate.video import prepare_offscreen_gl

        try:
            prepare_offscreen_gl()
        except ValueError as err:
            raise SystemExit(f"error: {err}") from None
    gl = {k: os.environ[k] for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM") if k in os.environ}
    try:
        return Cluster(options, gpu=gpu, env_vars=gl).__enter__()
    except ClusterError as err:
        raise SystemExit(f"error: {err}") from None


def run_on_cluster(cluster: Cluster, args: argparse.Namespace, agents: Sequence[Any],
                   entries: Sequence[dict[str, Any]], runs: list[Any], report: Any,
                   fps: float, dt: float, show: bool) -> None:
    """The command's episodes of every agent on ``cluster``, recorded as the sequential loop
    records them: the same report rows (``report.add("episodes", ...)``) in the same order,
    the agents' ``entries[k]["summary"]`` and ``runs`` (AgentRun: results and traces)."""
    from tqdm import tqdm

    from mppi_gym.evaluate.commands import episode_record
    from mppi_gym.evaluate.plots import AgentRun
    from mppi_gym.evaluation import summarize

    out: Path = args.out
    for agent in agents:  # built here for the checks and the report: the workers plan
        agent.close()  # (a GPU engine's buffers, say, are released; closing twice is harmless)
    runs.extend(AgentRun(a.spec.label, [], []) for a in agents)
    if not args.json:
        print(f"{args.id}: {', '.join(r.label for r in runs)}, {args.episodes} episodes "
              f"each from seed {args.seed} on {cluster.workers} Ray workers", file=sys.stderr)
    with tqdm(total=args.episodes * len(agents), desc="episodes", unit="episode",
              file=sys.stderr, disable=not show, dynamic_ncols=True) as bar:

        def done(k: int, result: Any, trace: EpisodeTrace) -> None:
            run, entry = runs[k], entries[k]
            run.results.append(result)
            run.traces.append(trace)
            entry["summary"] = summarize(run.results)
            report.add("episodes", episode_record(run.label, result, dt, trace.video, out,
                                                  trace.effort))
            bar.update(1)

        sweep_agents(cluster, args, agents, out, fps, done)


def sweep_agents(cluster: Cluster, args: argparse.Namespace, agents: Sequence[Any],
                 out: Path, fps: float,
                 on_episode: Callable[[int, Any, EpisodeTrace], None]) -> None:
    """Every agent's ``args.episodes`` episodes from ``args.seed`` on ``cluster``;
    ``on_episode(agent index, EpisodeResult, trace)`` for each, agent by agent in seed order,
    as the sequential loop gives them."""
    out_abs = out.resolve()
    workload = EvalWorkload(
        key=f"eval:{uuid.uuid4().hex}", env_id=args.id,  # one command's build, no other's
        env_kwargs=({**args.env_kwargs, "render_mode": "rgb_array"} if args.video
                    else dict(args.env_kwargs)),
        seed=args.seed, planner_options=tuple(args.planner_option),
        specs=tuple(a.spec for a in agents),
        options=AgentOptions(engine=args.engine, num_samples=args.samples,
                             horizon=args.horizon, engine_options=tuple(args.engine_option),
                             planner_settings=tuple(args.planner_setting), seed=args.seed),
        video=args.video, videos=str(out_abs / "videos"), fps=fps)
    episodes = [Episode(k, i, args.seed + i) for k in range(len(agents))
                for i in range(args.episodes)]

    def deliver(finished: Finished) -> None:
        trace = finished.recorder.traces[0]
        if trace.video is not None:  # the worker's absolute path, as the report's: under out
            trace.video = out / Path(trace.video).relative_to(out_abs)
        on_episode(finished.episode.agent, finished.result, trace)

    cluster.sweep(workload, episodes, deliver)
