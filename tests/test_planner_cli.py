"""``--planner`` and ``--planner-setting`` on ``mppi-gym run``, and planners as ``eval`` agents:
the chosen planner plans, its settings reach it and are reported, and a wrong one is one
``error:`` line (exit status 2)."""

from __future__ import annotations

import json

import pytest

from mppi_gym.cli import main

ENV = "mppi_gym/PointNav-v0"
SMALL = ["--engine", "mujoco", "--samples", "32", "--horizon", "4", "--env-kwarg",
         "max_episode_steps=5"]


def exit_status(argv: list[str]) -> int:
    """``main(argv)``'s exit status, argparse's own exits included."""
    try:
        return main(argv)
    except SystemExit as stop:
        return int(stop.code or 0)


def run_report(tmp_path, *args: str) -> dict:
    path = tmp_path / "run.json"
    assert main(["run", ENV, *SMALL, "--episodes", "1", "--json", str(path), *args]) == 0
    return json.loads(path.read_text())


def test_run_plans_with_the_planner_it_is_given(tmp_path):
    assert run_report(tmp_path)["planner"] == {"name": "MPPI", "settings": {}}
    cem = run_report(tmp_path, "--planner", "cem", "--planner-setting", "elite_fraction=0.25",
                     "--planner-setting", "std_min=0.1")["planner"]
    assert cem["name"] == "CEM"
    assert cem["settings"]["elite_fraction"] == 0.25 and cem["settings"]["std_min"] == 0.1
    assert run_report(tmp_path, "--planner", "ps")["planner"]["name"] == "PS"


@pytest.mark.parametrize(("args", "says"), [
    (["--planner", "cem", "--planner-setting", "elite=1"], "CEMSettings has no field 'elite'"),
    (["--planner", "cem", "--planner-setting", "elite_fraction=2"], "elite_fraction must lie"),
    (["--planner", "ps", "--planner-setting", "elite_fraction=0.2"], "PSSettings has no field"),
])
def test_run_refuses_settings_its_planner_does_not_have(args, says, capsys):
    assert main(["run", ENV, *SMALL, "--episodes", "1", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and says in err


def test_eval_compares_planners_on_the_same_episodes(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", ENV, "--agents", "mppi,ps,cem", "--episodes", "1", *SMALL,
                 "--planner-setting", "cem.elite_fraction=0.5", "--out", str(out)]) == 0
    report = json.loads((out / "episodes.json").read_text())
    agents = {a["label"]: a for a in report["agents"]}
    assert set(agents) == {"mppi", "ps", "cem"}
    assert agents["cem"]["settings"]["planner"]["settings"]["elite_fraction"] == 0.5
    assert agents["ps"]["kind"] == "ps" and agents["ps"]["settings"]["planner"]["name"] == "ps"
    assert sorted({e["agent"] for e in report["episodes"]}) == ["cem", "mppi", "ps"]
    capsys.readouterr()
    # A setting for no planner, or for one that is not among the agents' kinds, is refused.
    assert exit_status(["eval", ENV, "--agent", "random", "--episodes", "1", *SMALL[6:],
                        "--planner-setting", "cem.elite_fraction=0.5", "--out",
                        str(tmp_path / "e1")]) == 2
    assert "no agent is one" in capsys.readouterr().err
    assert exit_status(["eval", ENV, "--agent", "cem", "--episodes", "1", *SMALL,
                        "--planner-setting", "elite_fraction=0.5", "--out",
                        str(tmp_path / "e2")]) == 2
    assert "must be PLANNER.KEY=VALUE" in capsys.readouterr().err


PLANNERS_FILE = '''
from mppi_gym.planners import MPPI
class Mine(MPPI):
    name = "mine"
class Plain:
    pass
'''


def test_run_and_eval_take_a_planner_from_a_file(tmp_path):
    path = tmp_path / "mine.py"
    path.write_text(PLANNERS_FILE)
    assert run_report(tmp_path, "--planner", f"{path}:Mine")["planner"]["name"] == "mine"
    out = tmp_path / "cmp"
    assert main(["compare", ENV, "--agents", f"ps,{path}:Mine", "--episodes", "1", *SMALL,
                 "--out", str(out)]) == 0
    agents = json.loads((out / "episodes.json").read_text())["agents"]
    assert [a["label"] for a in agents] == ["ps", "Mine"]
    mine = agents[1]["settings"]["planner"]
    assert mine["name"] == f"{path}:Mine" and mine["class_name"] == "mine"
    assert mine["source"]["path"] == str(path.resolve()) and len(mine["source"]["sha256"]) == 64


@pytest.mark.parametrize(("spec", "says"), [
    ("no_such_planner_module:Planner", "no module named 'no_such_planner_module' on sys.path"),
    ("{dir}/absent.py:Planner", "does not exist"),
    ("{dir}/mine.py:Missing", "defines no 'Missing'"),
    ("{dir}/mine.py:Plain", "Plain is not a SamplingPlanner subclass"),
    ("mppi_gym.planners.base:SamplingPlanner", "defines no init_state and no update"),
])
def test_a_planner_reference_that_is_no_planner_is_refused(spec, says, tmp_path, capsys):
    (tmp_path / "mine.py").write_text(PLANNERS_FILE)
    spec = spec.format(dir=tmp_path)
    for argv in (["run", ENV, *SMALL, "--planner", spec],
                 ["eval", ENV, *SMALL, "--agent", spec, "--out", str(tmp_path / "e")]):
        assert exit_status(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and repr(spec) in err and says in err, err
