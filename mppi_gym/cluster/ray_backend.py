"""The Ray backend: episodes as tasks on long-lived workers, results back in seed order.

A :class:`Cluster` connects to Ray (or starts it on this machine) and keeps a pool of workers,
Ray actors of :class:`EpisodeWorker`, one per GPU or per ``cores`` CPU cores. A sweep hands the
workers :class:`Episode` s of a :class:`Workload`: the workload says how to build the world and
its agents (``build(cores)``, run once per worker and kept between episodes: no rebuild and no
recompilation per episode) and which recorder an episode gets. Each episode runs through the
one episode loop (:func:`mppi_gym.evaluation.run_episode`), so it resets the world with its
seed and the agent exactly as the sequential loop does; a policy whose draws depend on how
many episodes it ran before (``RandomPolicy``) is told the episode's place first
(``start_episode(index)``). The same seeds therefore give the same results as a sequential run.

A worker that dies mid-episode (its process killed, its node lost) is replaced by a fresh one
and the episode runs again there; every episode is delivered exactly once, in the order given
(finished ones wait for those before them). Ctrl-C or an episode's error kills the workers
(their work stops), delivers the finished episodes, in order, and raises on.

Ray is imported only by :meth:`Cluster.__enter__` (``pip install 'mppi-gym[ray]'``).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import logging
import socket
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

from mppi_gym.cluster.options import LOCAL, ClusterOptions
from mppi_gym.evaluation import EpisodeResult, Policy, StepRecorder, run_episode

__all__ = ["WORKER_PREFIX", "Cluster", "ClusterError", "Episode", "EpisodeWorker", "Finished",
           "Workload", "require_ray"]

INSTALL = "pip install 'mppi-gym[ray]'"
WORKER_PREFIX = "mppi_gym_worker"  # the workers' actor names: PREFIX_<cluster>_<n>
MAX_LOST = 3  # workers an episode may lose (die under it) before the sweep gives up
WAIT_S = 0.5  # ray.wait's slice: Ctrl-C is seen between slices


class ClusterError(RuntimeError):
    """A cluster that cannot run the sweep (Ray missing, an address that does not answer, too
    few resources, an episode that keeps killing its workers): one line for the user."""


@dataclasses.dataclass(frozen=True)
class Episode:
    """One episode of a sweep: ``agent`` indexes the workload's agents, ``index`` is the
    episode's place in that agent's sequential run (0, 1, ...) and ``seed`` its world seed."""

    agent: int
    index: int
    seed: int


@dataclasses.dataclass
class Finished:
    """An episode that ran: its result and the recorder it had (None without one)."""

    episode: Episode
    result: EpisodeResult
    recorder: Any = None


class Workload(Protocol):
    """What a worker builds and runs; picklable (it travels to the workers).

    ``key`` names the world and agents: a worker keeps what it built for a key and builds again
    only for another. ``build(cores)`` returns the world and the agents, in the order
    :attr:`Episode.agent` indexes (``cores``: the CPU cores the worker holds, e.g. the mujoco
    engine's threads). ``recorder(episode)`` returns the episode's step recorder or None; it
    comes back with the result, so it must pickle after the episode.
    """

    @property
    def key(self) -> str: ...

    def build(self, cores: int) -> tuple[Any, Sequence[Policy]]: ...

    def recorder(self, episode: Episode) -> StepRecorder | None: ...


class EpisodeWorker:
    """A worker: builds the workload's world and agents once, then runs episode after episode
    on them. Made a Ray actor by :class:`Cluster`; a plain object in a test."""

    def __init__(self, cores: int = 1) -> None:
        self.cores = cores
        self.key: str | None = None
        self.env: Any = None
        self.policies: Sequence[Policy] = ()

    def run(self, workload: Workload, episode: Episode) -> Finished:
        """Run ``episode`` of ``workload`` (building it first where this worker has not)."""
        if workload.key != self.key:
            self.close()
            self.env, self.policies = workload.build(self.cores)
            self.key = workload.key
        policy = self.policies[episode.agent]
        start = getattr(policy, "start_episode", None)
        if callable(start):  # its draws follow the episode's place in a sequential run
            start(episode.index)
        recorder = workload.recorder(episode)
        # Without a recorder, the call is the three-argument one of the sequential loop.
        result = (run_episode(self.env, policy, episode.seed) if recorder is None
                  else run_episode(self.env, policy, episode.seed, recorder))
        return Finished(episode, result, recorder)

    def close(self) -> None:
        """Close the world and agents built for the last key."""
        for policy in self.policies:
            close = getattr(policy, "close", None)
            if close is not None:
                close()
        if self.env is not None:
            self.env.close()
        self.key, self.env, self.policies = None, None, ()


def require_ray() -> Any:
    """The ``ray`` module; a :class:`ClusterError` saying how to install it where it is not."""
    try:
        import ray
    except ImportError as err:
        raise ClusterError(f"--ray needs Ray ({err}): {INSTALL}") from None
    return ray


def _check_answers(address: str, timeout_s: float) -> None:
    """A :class:`ClusterError` unless ``HOST:PORT`` (or ``ray://HOST:PORT``) takes a TCP
    connection within ``timeout_s``: Ray itself would retry for a long while, then fail with
    pages of log."""
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        why = "no answer" if isinstance(err, TimeoutError) else (err.strerror or str(err))
        raise ClusterError(f"Ray cluster at {address} does not answer ({why} within "
                           f"{timeout_s:g} s); is `ray start --head` running there?") from None


class Cluster:
    """A pool of episode workers on a Ray cluster, as a context manager.

    ``with Cluster(options, gpu=True) as cluster: cluster.sweep(workload, episodes, on_result)``.
    Entering connects (reusing a Ray instance this process already has; else starting one on
    this machine for :data:`~mppi_gym.cluster.options.LOCAL`, or joining ``options.address``)
    and sizes the pool; workers start at the first sweep and serve the next ones. Leaving kills
    them and shuts Ray down where it started it.

    Args:
        options: where and how many workers.
        gpu: the agents plan on a GPU engine: one worker per GPU where the cluster has GPUs.
        env_vars: environment variables every worker starts with (e.g. ``MUJOCO_GL``, which
            MuJoCo reads when it is imported, before any workload arrives).
    """

    def __init__(self, options: ClusterOptions, gpu: bool = False,
                 env_vars: Mapping[str, str] | None = None) -> None:
        self.options = options
        self.gpu = gpu
        self.ray: Any = None
        self.owned = False
        self.workers = 0
        self.gpus_per_worker = 0
        self.restarts = 0  # workers replaced after dying under an episode
        # Seconds from the last sweep's start to each episode's arrival here, in arrival
        # order: after the first ``workers`` arrivals (the workers' start and build) their
        # spacing is the cluster's steady rate.
        self.arrivals_s: list[float] = []
        self.env_vars = dict(env_vars or {})
        self._actors: list[Any] = []
        self._actor_class: Any = None
        self._spawned = 0
        self._name = uuid.uuid4().hex[:8]

    # ------------------------------------------------------------------ connection

    def __enter__(self) -> Cluster:
        ray = require_ray()
        address = self.options.address
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
            if address == LOCAL:
                kwargs["include_dashboard"] = False
            else:
                if address != "auto":
                    _check_answers(address, self.options.timeout_s)
                kwargs["address"] = address
            try:
                ray.init(**kwargs)
            except Exception as err:  # Ray raises ConnectionError, RuntimeError, ValueError
                line = (str(err).strip().splitlines() or [type(err).__name__])[0]
                raise ClusterError(f"cannot join the Ray cluster at {address}: {line}") from None
            self.owned = True
        self.ray = ray
        try:
            self._size()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _size(self) -> None:
        resources = self.ray.cluster_resources()
        cpus, gpus = int(resources.get("CPU", 0)), int(resources.get("GPU", 0))
        cores, asked = self.options.cores, self.options.workers
        self.gpus_per_worker = 1 if self.gpu and gpus > 0 else 0
        room = min(gpus, cpus // cores) if self.gpus_per_worker else cpus // cores
        where = "this machine" if self.options.address == LOCAL else self.options.address
        have = f"{cpus} CPUs" + (f" and {gpus} GPUs" if self.gpus_per_worker else "")
        if room < 1:
            raise ClusterError(f"the Ray cluster on {where} has {cpus} CPUs, fewer than "
                               f"--ray-cores {cores}")
        if asked is not None and asked > room:
            need = (f"{asked} GPUs and {asked * cores} CPUs" if self.gpus_per_worker
                    else f"{asked * cores} CPUs")
            raise ClusterError(f"--ray-workers {asked} with --ray-cores {cores} need {need}; "
                               f"the Ray cluster on {where} has {have}")
        self.workers = asked or room

    def __exit__(self, *exc: object) -> None:
        self._stop()
        if self.owned and self.ray is not None:
            self.ray.shutdown()
            self.owned = False

    def describe(self) -> dict[str, Any]:
        """What a report says of the cluster: address, workers, cores and GPUs per worker,
        workers replaced so far, Ray's version, and the last sweep's ``arrivals_s``."""
        return {"address": self.options.address, "workers": self.workers,
                "cores_per_worker": self.options.cores, "gpus_per_worker": self.gpus_per_worker,
                "workers_replaced": self.restarts,
                "ray": getattr(self.ray, "__version__", None),
                "arrivals_s": list(self.arrivals_s)}

    # ------------------------------------------------------------------ workers

    def _spawn(self) -> Any:
        if self._actor_class is None:
            self._actor_class = self.ray.remote(EpisodeWorker)
        name = f"{WORKER_PREFIX}_{self._name}_{self._spawned}"
        self._spawned += 1
        options: dict[str, Any] = {"name": name, "num_cpus": self.options.cores,
                                   "num_gpus": self.gpus_per_worker}
        if self.env_vars:
            options["runtime_env"] = {"env_vars": self.env_vars}
        actor = self._actor_class.options(**options).remote(self.options.cores)
        self._actors.append(actor)
        return actor

    def _drop(self, actor: Any) -> None:
        if actor in self._actors:
            self._actors.remove(actor)
        with contextlib.suppress(Exception):  # already gone: nothing to stop
            self.ray.kill(actor)

    def _stop(self) -> None:
        """Kill every worker: their running episodes stop; the next sweep starts new ones."""
        for actor in list(self._actors):
            self._drop(actor)

    # ------------------------------------------------------------------ the sweep

    def sweep(self, workload: Workload, episodes: Sequence[Episode],
              on_result: Callable[[Finished], None]) -> None:
        """Run ``episodes`` of ``workload`` on the workers; ``on_result`` gets each once, in
        the order of ``episodes`` (a finished one waits for those before it).

        A worker that dies under an episode is replaced and the episode runs again on the new
        one (:data:`MAX_LOST` times at most). On Ctrl-C, an episode's error or any other stop,
        the workers are killed, ``on_result`` gets the episodes that finished (in order, with
        gaps) and the exception is raised on.

        Raises:
            ClusterError: an episode lost :data:`MAX_LOST` workers.
        """
        if self.ray is None:
            raise RuntimeError("Cluster.sweep runs inside `with Cluster(...) as cluster:`")
        ray = self.ray
        from ray.exceptions import RayActorError, WorkerCrashedError

        place = {episode: i for i, episode in enumerate(episodes)}
        todo = collections.deque(episodes)
        done: dict[int, Finished] = {}
        lost: collections.Counter[Episode] = collections.Counter()
        running: dict[Any, tuple[Any, Episode]] = {}
        delivered = 0
        began = time.perf_counter()
        self.arrivals_s = []
        while len(self._actors) < min(self.workers, len(episodes)):
            self._spawn()
        idle = list(self._actors)
        shipped = ray.put(workload)  # sent to the object store once, not with every episode
        try:
            while todo or running:
                while todo and idle:
                    actor, episode = idle.pop(), todo.popleft()
                    running[actor.run.remote(shipped, episode)] = (actor, episode)
                ready, _ = ray.wait(list(running), num_returns=1, timeout=WAIT_S)
                for ref in ready:
                    actor, episode = running.pop(ref)
                    try:
                        finished = ray.get(ref)
                    except (RayActorError, WorkerCrashedError) as err:
                        lost[episode] += 1
                        if lost[episode] >= MAX_LOST:
                            raise ClusterError(
                                f"episode seed {episode.seed} (agent {episode.agent}) lost "
                                f"{lost[episode]} workers: {type(err).__name__}") from None
                        self._drop(actor)
                        self.restarts += 1
                        idle.append(self._spawn())
                        todo.appendleft(episode)
                        continue
                    idle.append(actor)
                    self.arrivals_s.append(time.perf_counter() - began)
                    done[place[episode]] = finished
                    while delivered in done:
                        on_result(done.pop(delivered))
                        delivered += 1
        except BaseException:
            self._stop()
            for i in sorted(done):
                on_result(done.pop(i))
            raise
