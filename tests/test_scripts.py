"""The scripts: the table script writes one JSON per table, the Brax trainer its report."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_panda_tables_writes_one_file_per_table(tmp_path):
    tables = _load("panda_tables")
    assert tables.main(["reach", "--engine", "mujoco", "--samples", "16", "--episodes", "2",
                        "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "reach_mujoco_k16.json").read_text())
    assert doc["table"] == "reach" and "--samples 16" in doc["command"]
    (run,) = doc["runs"]
    assert run["config"]["num_samples"] == 16 and run["summary"]["episodes"] == 2
    assert [e["seed"] for e in run["episodes"]] == [0, 1]
    assert run["planner_randomization"] == {"body_mass": {}, "geom_friction": {},
                                            "geom_size": {}}


def test_train_brax_reports_like_the_mppi_runs(tmp_path):
    pytest.importorskip("brax")
    train = _load("train_brax")
    out = tmp_path / "brax.json"
    assert train.main(["mppi_gym/PointNav-v0", "--timesteps", "2048", "--num-envs", "8",
                       "--layouts", "2", "--episodes", "2", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["policy"] == "brax PPO (MJX)" and "--timesteps 2048" in doc["command"]
    assert doc["config"]["num_envs"] == 8 and doc["layouts"] == 2
    assert doc["summary"]["episodes"] == 2 and [e["seed"] for e in doc["episodes"]] == [0, 1]
    assert doc["progress"] and doc["progress"][0]["step"] == 0


def test_rl_results_keeps_start_poses_apart(tmp_path):
    results = _load("rl_results")
    box = "mppi_gym/OmniPushBox-v0"
    assert results.folder_of(box, {"reward": "shaped", "reward_weights": {}}) == "omni_push_box"
    assert results.folder_of(box, {"start": "B", "reward": "shaped"}) == "omni_push_box_B"
    with pytest.raises(SystemExit, match=r"no folder in TASKS for .*start='C'"):
        results.folder_of(box, {"start": "C"})
    # a compare run in the wrong folder: its options are not the folder's
    (tmp_path / "omni_push_box_B").mkdir()
    (tmp_path / "omni_push_box_B" / "episodes.json").write_text(json.dumps(
        {"complete": True, "env_id": box, "env_kwargs": {}, "episodes": [], "agents": []}))
    with pytest.raises(SystemExit, match=r"is a run of mppi_gym/OmniPushBox-v0, but "
                                         r"omni_push_box_B is mppi_gym/OmniPushBox-v0, start='B'"):
        results.main([str(tmp_path)])
