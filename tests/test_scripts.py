"""The table script: one JSON per table, each run with its summary, episodes and planner ranges."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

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
