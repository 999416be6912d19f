"""Seed sweeps of the SB3 baselines (``scripts/train_sb3.py --seeds``, ``--ray``): one run per
training seed, the same run with and without Ray, a failing seed recorded while the others
finish, and bad input refused with the value named.

Every run is PointNav PPO for 256 steps (two 128-step rollouts), 50-step episodes, one curve
and one final evaluation episode; Ray is a local instance of two CPUs in this process.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from mppi_gym.agents.baselines import algorithm
from mppi_gym.evaluate.sb3_runs import seed_list, spread
from mppi_gym.evaluation import episode_differences

ENV = "mppi_gym/PointNav-v0"
TINY = ["--algo", "PPO", "--timesteps", "256", "--hp", "n_steps=128", "--hp", "batch_size=64",
        "--hp", "n_epochs=2", "--eval-every", "128", "--eval-episodes", "1", "--episodes", "1",
        "--env-kwarg", "max_episode_steps=50"]
SEEDS = "0-2"
BROKEN = 2  # its folder is a file: the run cannot save there


def script() -> Any:
    path = Path(__file__).resolve().parents[1] / "scripts" / "train_sb3.py"
    spec = importlib.util.spec_from_file_location("train_sb3", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def sweep(out: Path, *extra: str) -> tuple[int, dict[str, Any]]:
    """The tiny sweep over :data:`SEEDS` into ``out`` (seed :data:`BROKEN` made to fail):
    exit status and ``sweep.json``."""
    out.mkdir(parents=True)
    (out / f"seed{BROKEN}").write_text("not a folder")
    status = script().main([ENV, *TINY, "--seeds", SEEDS, "--out", str(out), *extra])
    return status, json.loads((out / "sweep.json").read_text())


@pytest.fixture(scope="module")
def sequential(tmp_path_factory) -> tuple[Path, int, dict[str, Any]]:
    out = tmp_path_factory.mktemp("sweeps") / "here"
    return (out, *sweep(out))


@pytest.fixture(scope="module")
def on_ray(tmp_path_factory) -> tuple[Path, int, dict[str, Any]]:
    ray = pytest.importorskip("ray")
    import logging

    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING,
             log_to_driver=False)
    try:
        out = tmp_path_factory.mktemp("sweeps") / "ray"
        yield (out, *sweep(out, "--ray", "--ray-workers", "2"))
    finally:
        ray.shutdown()


def test_a_sweep_trains_one_run_per_seed_and_keeps_going_past_a_failure(sequential):
    out, status, doc = sequential
    assert status == 1  # a seed failed
    assert doc["seeds"] == [0, 1, 2] and doc["complete"] is True and doc["failed"] == [BROKEN]
    assert doc["cluster"] is None and doc["settings"]["threads"] == 1
    ok, broken = doc["runs"][:2], doc["runs"][2]
    assert [r["seed"] for r in doc["runs"]] == [0, 1, 2]
    assert broken["ok"] is False and broken["error"].startswith("FileExistsError")
    for row in ok:
        report = json.loads((out / f"seed{row['seed']}" / "report.json").read_text())
        training = report["training"]
        assert row["ok"] and report["training"]["seed"] == row["seed"]
        assert training["trained_steps"] == row["trained_steps"] == 256
        assert training["wall_s"] > 0 and training["cpu_s"] > 0 and training["threads"] == 1
        assert report["machine"]["cpu"] and report["host"] == row["host"]
        assert row["success_rate"] == report["summary"]["success_rate"]
        assert row["mean_return"] == pytest.approx(report["episodes"][0]["return"])
        for name in ("model.zip", "last.zip", "curve.png"):
            assert (out / f"seed{row['seed']}" / name).is_file()
    assert ok[0]["mean_return"] != ok[1]["mean_return"]  # the seed matters
    returns = [r["mean_return"] for r in ok]
    assert doc["mean_return"] == spread(returns)
    assert doc["mean_return"]["count"] == 2
    assert doc["mean_return"]["std"] == pytest.approx(np.std(returns))


def test_ray_workers_give_each_seed_the_run_it_has_here(sequential, on_ray):
    here, status_here, doc_here = sequential
    there, status, doc = on_ray
    assert status == status_here == 1 and doc["failed"] == [BROKEN]
    assert doc["cluster"]["workers"] == 2 and doc["cluster"]["cores_per_worker"] == 1
    assert doc["runs"][2]["error"].startswith("FileExistsError")
    for a, b in zip(doc_here["runs"][:2], doc["runs"][:2], strict=True):
        assert (a["seed"], a["mean_return"], a["success_rate"], a["last_mean_return"]) == (
            b["seed"], b["mean_return"], b["success_rate"], b["last_mean_return"])
        ra, rb = (json.loads((d / f"seed{a['seed']}" / "report.json").read_text())
                  for d in (here, there))
        assert episode_differences(ra["episodes"], rb["episodes"], rtol=0, atol=0) == []
        assert ([p["mean_return"] for p in ra["training"]["curve"]]
                == [p["mean_return"] for p in rb["training"]["curve"]])
        # The weights themselves, bit for bit.
        wa, wb = (algorithm("PPO").load(d / f"seed{a['seed']}" / "last.zip", device="cpu")
                  .policy.state_dict() for d in (here, there))
        assert all(bool((wa[k] == wb[k]).all()) for k in wa)
    assert doc["mean_return"] == doc_here["mean_return"]


def test_seed_lists():
    assert seed_list("0,1,2") == [0, 1, 2]
    assert seed_list("0-4") == [0, 1, 2, 3, 4]
    assert seed_list("3, 0-1") == [3, 0, 1]
    for bad, message in (("", "expected seeds"), ("2-1", "expected seeds"),
                         ("-1", "expected seeds"), ("a", "got 'a'"),
                         ("0-2,1", r"seeds \[1\] appear twice")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            seed_list(bad)


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "0-x"], "argument --seeds: expected seeds like 0,1,2 or 0-4"),
    (["--seeds", "0,1", "--seed", "3"], "--seed 3 and --seeds 0,1: give one"),
    (["--ray"], "--ray runs a seed sweep on Ray workers: add --seeds LIST"),
    (["--seeds", "0", "--resume", "x.zip"], "--resume x.zip goes on from one run's"),
    (["--seed", "-1"], "seed must be an int >= 0, got -1"),
])
def test_bad_sweep_arguments_are_refused_naming_the_value(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        script().main([ENV, *TINY, "--out", str(tmp_path / "x"), *argv])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # refused before anything ran


def test_a_cluster_too_small_is_one_line(on_ray, tmp_path, capsys):
    assert script().main([ENV, *TINY, "--seeds", "0", "--out", str(tmp_path / "x"), "--ray",
                          "--ray-workers", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --ray-workers 5 with --ray-cores 1 need 5 CPUs; the Ray cluster on "
                   "this machine has 2 CPUs"]
    assert not (tmp_path / "x" / "sweep.json").exists()
