"""The one CLI: list, run (with JSON), and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mppi_gym.cli import main
from mppi_gym.evaluation import episode_differences


def test_list(capsys):
    assert main(["list"]) == 0
    assert "mppi_gym/PointNav-v0" in capsys.readouterr().out


def test_run_writes_a_report(tmp_path, capsys):
    path = tmp_path / "run.json"
    code = main(["run", "mppi_gym/PointNav-v0", "--episodes", "1", "--seed", "2",
                 "--samples", "64", "--horizon", "12", "--engine", "mujoco", "--json", str(path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "successes" in out and "act time [ms]" in out
    report = json.loads(path.read_text())
    assert report["command"].startswith("mppi-gym run mppi_gym/PointNav-v0")
    assert report["config"]["num_samples"] == 64 and report["config"]["horizon"] == 12
    assert report["engine"] == "mujoco" and report["machine"]["cores"] >= 1
    assert "gpu" in report["machine"]  # None here; the card's name on a GPU machine
    assert len(report["episodes"]) == 1 and report["episodes"][0]["seed"] == 2
    assert report["summary"]["episodes"] == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "mppi_gym/Nope-v0"], "unknown task id 'mppi_gym/Nope-v0'"),
        (["run", "mppi_gym/PointNav-v0", "--samples", "0"], r"num_samples \(K\) must be >= 1"),
        (["run", "mppi_gym/PointNav-v0", "--horizon", "0"], r"horizon \(T\) must be >= 1"),
    ],
)
def test_run_errors(argv, message):
    with pytest.raises(SystemExit, match=message):
        main(argv)


def test_bad_engine_and_episodes(capsys):
    with pytest.raises(SystemExit):
        main(["run", "mppi_gym/PointNav-v0", "--engine", "physx"])
    assert "invalid choice: 'physx'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", "mppi_gym/PointNav-v0", "--episodes", "0"])
    assert "--episodes must be >= 1" in capsys.readouterr().err


def test_env_kwargs_reach_the_env(tmp_path):
    path = tmp_path / "push.json"
    assert main(["run", "mppi_gym/PandaPush-v0", "--episodes", "1", "--samples", "16",
                 "--env-kwarg", "goal_pose=2", "--env-kwarg", "success_cost=5.0",
                 "--engine", "mujoco", "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    assert report["env_kwargs"] == {"goal_pose": 2, "success_cost": 5.0}
    # A success threshold of 5.0 is met as soon as the block settles.
    assert report["episodes"][0]["is_success"]


def test_bad_env_kwarg(capsys):
    with pytest.raises(SystemExit):
        main(["run", "mppi_gym/PandaPush-v0", "--env-kwarg", "goal_pose"])
    assert "--env-kwarg wants KEY=VALUE" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="goal_pose must be one of"):
        main(["run", "mppi_gym/PandaPush-v0", "--episodes", "1", "--env-kwarg", "goal_pose=7"])


def test_point_nav_runs_give_the_committed_results(tmp_path):
    """`mppi-gym run` on seeds 0.. reproduces the committed reference episode for episode
    (benchmarks/point_nav_cpu.json, 100 episodes; the first three here)."""
    reference = json.loads((Path(__file__).parents[1] / "benchmarks" / "point_nav_cpu.json")
                           .read_text())
    path = tmp_path / "run.json"
    assert main(["run", "mppi_gym/PointNav-v0", "--episodes", "3", "--seed", "0",
                 "--engine", "mujoco", "--json", str(path)]) == 0
    run = json.loads(path.read_text())
    assert run["config"] == reference["config"]
    assert episode_differences(reference["episodes"][:3], run["episodes"]) == []
    # The comparison is sharp: one changed result is found.
    changed = [dict(run["episodes"][0], path_length=run["episodes"][0]["path_length"] * 1.001)]
    assert episode_differences(reference["episodes"][:1], changed) != []
