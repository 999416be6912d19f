"""``--ray``: episodes on Ray workers give the sequential run's episodes, a worker killed
mid-sweep loses none, Ctrl-C keeps what finished, and bad input or an address that does not
answer is one line.

A two-worker Ray instance (2 CPUs) runs in this process for the whole module; every sweep
runs PointNav with a small planner (K 32) on the mujoco engine and short episodes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from mppi_gym.cli import main
from mppi_gym.cluster.options import ClusterOptions
from mppi_gym.cluster.ray_backend import WORKER_PREFIX, Cluster, ClusterError, require_ray
from mppi_gym.evaluation import episode_differences

ray = pytest.importorskip("ray")

ENV = "mppi_gym/PointNav-v0"
EPISODES = 4
COMPARE = ["compare", ENV, "--agents", "mppi,random", "--episodes", str(EPISODES),
           "--samples", "32", "--engine", "mujoco", "--env-kwarg", "max_episode_steps=100",
           "--json"]


def run(argv: list[str]) -> int:
    """``main(argv)``'s exit status, argparse's own exits included."""
    try:
        return main(argv)
    except SystemExit as stop:
        return int(stop.code or 0) if not isinstance(stop.code, str) else 2


@pytest.fixture(scope="module")
def two_workers():
    """A local Ray instance with room for two one-core workers, shut down after the module."""
    import logging

    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING,
             log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def sequential(tmp_path_factory) -> dict[str, Any]:
    """The sequential run of :data:`COMPARE` (no Ray): the reference every sweep must give."""
    out = tmp_path_factory.mktemp("sequential")
    assert run([*COMPARE, "--out", str(out)]) == 0
    return json.loads((out / "episodes.json").read_text())


def live_workers() -> list[str]:
    """The names of this job's workers that are alive."""
    names = []
    for name in ray.util.list_named_actors():
        if name.startswith(WORKER_PREFIX):
            try:
                ray.get_actor(name)
            except ValueError:  # dead, name not yet released
                continue
            names.append(name)
    return sorted(names)


def when_episodes(path: Path, count: int, act: Any, timeout_s: float = 120) -> threading.Thread:
    """A thread that calls ``act()`` once the report at ``path`` holds ``count`` episodes."""
    def watch() -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                if len(json.loads(path.read_text())["episodes"]) >= count:
                    act()
                    return
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.05)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def when_workers(act: Any, timeout_s: float = 120) -> threading.Thread:
    """A thread that calls ``act()`` once a worker of this job is alive."""
    def watch() -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if live_workers():
                act()
                return
            time.sleep(0.02)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def test_two_workers_give_the_sequential_episodes(two_workers, sequential, tmp_path):
    out = tmp_path / "ray"
    assert run([*COMPARE, "--out", str(out), "--ray", "--ray-workers", "2"]) == 0
    report = json.loads((out / "episodes.json").read_text())
    assert report["complete"] is True
    assert report["cluster"]["workers"] == 2 and report["cluster"]["workers_replaced"] == 0
    # One arrival per episode, in the order they came: the sweep's steady rate is read off it.
    arrivals = report["cluster"]["arrivals_s"]
    assert len(arrivals) == 2 * EPISODES and arrivals == sorted(arrivals) and arrivals[0] > 0
    # Same rows in the same order (agent by agent, seed order), same results: MPPI's and the
    # random agent's, whose draws follow the episode's place in the run.
    assert [(e["agent"], e["seed"]) for e in report["episodes"]] == [
        (e["agent"], e["seed"]) for e in sequential["episodes"]]
    assert episode_differences(sequential["episodes"], report["episodes"]) == []
    assert [a["summary"]["successes"] for a in report["agents"]] == [
        a["summary"]["successes"] for a in sequential["agents"]]
    assert live_workers() == []  # the sweep's workers are gone with it


def test_a_worker_killed_mid_sweep_loses_no_episode(two_workers, sequential, tmp_path):
    out = tmp_path / "killed"
    killed: list[str] = []

    def kill_one() -> None:
        names = live_workers()
        if names:
            ray.kill(ray.get_actor(names[0]))
            killed.append(names[0])

    # As soon as the sweep's workers exist: each is then building its world and planner
    # inside its first episode (seconds), so the kill lands under an episode however fast
    # the machine. Waiting for a finished episode instead raced the sweep's end on a quiet
    # machine.
    watcher = when_workers(kill_one)
    assert run([*COMPARE, "--out", str(out), "--ray", "--ray-workers", "2"]) == 0
    watcher.join(timeout=5)
    assert killed, "no worker was killed"
    report = json.loads((out / "episodes.json").read_text())
    assert report["complete"] is True
    assert report["cluster"]["workers_replaced"] >= 1  # the kill landed under an episode
    keys = [(e["agent"], e["seed"]) for e in report["episodes"]]
    assert sorted(keys) == sorted(set(keys))  # every episode once
    assert keys == [(e["agent"], e["seed"]) for e in sequential["episodes"]]
    assert episode_differences(sequential["episodes"], report["episodes"]) == []


def test_ctrl_c_stops_the_workers_and_keeps_what_finished(two_workers, tmp_path, capsys):
    out = tmp_path / "stopped"
    argv = [*COMPARE, "--out", str(out), "--ray", "--ray-workers", "2"]
    argv[argv.index(str(EPISODES))] = "10"  # enough left to interrupt
    # Python raises KeyboardInterrupt on SIGINT only where it installed its handler, which it
    # does not when the process starts with SIGINT ignored (a job that a non-interactive shell
    # started with `&`, as a CI runner may): set it here, or the sweep runs to its end.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        when_episodes(out / "episodes.json", 1, lambda: os.kill(os.getpid(), signal.SIGINT))
        assert run(argv) == 130
    finally:
        signal.signal(signal.SIGINT, previous)
    report = json.loads((out / "episodes.json").read_text())
    assert report["complete"] is False and report["stopped"] == "KeyboardInterrupt"
    keys = [(e["agent"], e["seed"]) for e in report["episodes"]]
    assert 1 <= len(keys) < 20 and keys == sorted(set(keys), key=keys.index)
    assert keys == sorted(keys, key=lambda k: (k[0] != "mppi", k[1]))  # seed order, agent-major
    assert live_workers() == []  # their work stopped


def test_reproduce_on_workers_makes_the_sequential_run(two_workers, tmp_path):
    runs = {}
    for name, extra in (("seq", []), ("ray", ["--ray", "--ray-workers", "2"])):
        out = tmp_path / name
        assert run(["reproduce", "--quick", "--only", "1_point_nav", "--out", str(out),
                    *extra]) == 0
        runs[name] = json.loads((out / "runs" / "1_point_nav_mujoco.json").read_text())
    assert runs["ray"]["complete"] is True and runs["ray"]["cluster"]["workers"] == 2
    assert [e["seed"] for e in runs["ray"]["episodes"]] == [0, 1]
    assert episode_differences(runs["seq"]["episodes"], runs["ray"]["episodes"]) == []


@pytest.mark.parametrize("argv, message", [
    (["--ray-workers", "0", "--ray"], "--ray-workers: must be >= 1, got 0"),
    (["--ray", "--ray-cores", "-2"], "--ray-cores: must be >= 1, got -2"),
    (["--ray", "--ray-timeout", "0"], "--ray-timeout: must be a positive number, got 0"),
    (["--ray", "http://head"], "expected auto, ray://HOST:PORT or HOST:PORT"),
    (["--ray-workers", "2"], "--ray-workers 2 sets the Ray workers; add --ray"),
    (["--ray", "--ray-workers", "5"], "--ray-workers 5 with --ray-cores 1 need 5 CPUs"),
])
def test_bad_ray_options_are_one_line_naming_the_value(two_workers, argv, message, tmp_path,
                                                        capsys):
    assert run(["eval", ENV, "--agent", "random", "--episodes", "1", "--out",
                str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x" / "episodes.json").exists()  # refused before any report


def test_cluster_options_in_code_are_checked_too():
    with pytest.raises(ValueError, match="workers must be a positive integer, got 0"):
        ClusterOptions(workers=0)
    with pytest.raises(ValueError, match="cores per worker must be a positive integer, got 0"):
        ClusterOptions(cores=0)
    with pytest.raises(ValueError, match="expected auto"):
        ClusterOptions(address="head")


# Port 9 on this machine refuses; 192.0.2.1 (TEST-NET-1) is unrouted: no answer, or none
# within the timeout.
@pytest.mark.parametrize("address, why", [("127.0.0.1:9", "refused"),
                                          ("ray://192.0.2.1:10001", "")])
def test_an_address_that_does_not_answer_is_one_line(address, why, tmp_path):
    # A process of its own: this one's Ray instance would be reused, whatever the address.
    done = subprocess.run(
        [sys.executable, "-m", "mppi_gym.cli", "reproduce", "--quick", "--only", "1_point_nav",
         "--out", str(tmp_path), "--ray", address, "--ray-timeout", "2"],
        capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"error: Ray cluster at {address} does not answer")
    assert why in lines[0].lower()


def test_missing_ray_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ClusterError, match=r"pip install 'mppi-gym\[ray\]'"):
        require_ray()
    with pytest.raises(ClusterError, match="pip install"), Cluster(ClusterOptions()):
        pass
