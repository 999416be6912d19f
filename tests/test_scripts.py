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
    # Every local device, recorded: on this CPU, one.
    assert doc["device_count"] == 1 and doc["device_kinds"] == ["cpu"]
    assert doc["final_metrics"]["training/devices"] == 1


def test_rl_results_keeps_start_poses_apart(tmp_path):
    from mppi_gym.evaluate.rl_results import folder_of

    results = _load("rl_results")
    box = "mppi_gym/OmniPushBox-v0"
    assert folder_of(box, {"reward": "shaped", "reward_weights": {}}) == "omni_push_box"
    assert folder_of(box, {"start": "B", "reward": "shaped"}) == "omni_push_box_B"
    with pytest.raises(SystemExit, match=r"no folder in TASKS for .*start='C'"):
        folder_of(box, {"start": "C"})
    # a compare run in the wrong folder: its options are not the folder's
    (tmp_path / "omni_push_box_B").mkdir()
    (tmp_path / "omni_push_box_B" / "episodes.json").write_text(json.dumps(
        {"complete": True, "env_id": box, "env_kwargs": {}, "episodes": [], "agents": []}))
    with pytest.raises(SystemExit, match=r"is a run of mppi_gym/OmniPushBox-v0, but "
                                         r"omni_push_box_B is mppi_gym/OmniPushBox-v0, start='B'"):
        results.main([str(tmp_path)])


def test_rl_results_reports_brax_runs_with_their_budget(tmp_path, monkeypatch):
    # The committed PointNav compare run holds Brax PPO agents; their reports (beside the .npz)
    # and the earlier CPU attempts, written before the reward option, are read from runs/.
    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(root)  # the compare run names its agents' paths from the repository
    rl = root / "benchmarks" / "rl"
    compare = json.loads((rl / "point_nav" / "episodes.json").read_text())
    paths = [Path(a["settings"]["path"]) for a in compare["agents"] if a["kind"] == "brax"]
    assert paths
    (tmp_path / "point_nav").mkdir()
    (tmp_path / "point_nav" / "episodes.json").write_text(json.dumps(compare))
    runs = [path.parent.name for path in paths] + ["brax_ppo_point_nav_cpu"]
    for run in runs:
        (tmp_path / "runs" / run).mkdir(parents=True)
        for f in (rl / "runs" / run).glob("brax_ppo_*.json"):
            (tmp_path / "runs" / run / f.name).write_text(f.read_text())
    results = _load("rl_results")
    assert results.main([str(tmp_path)]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| brax: ")}
    assert len(rows) == len(paths)
    for path in paths:
        report = json.loads(path.with_suffix(".json").read_text())
        row = rows[f"| brax: {path.parent.name}/{path.name}"]
        assert f"Brax PPO, {report['train_steps']:,} steps" in row
        assert f"({report['train_steps_per_s']:,.0f} steps/s) on {report['machine']['gpu']}" in row
        assert "reward shaped (potential γ 0.99)" in row
    attempts = [line for line in text.split("## Every Brax PPO training attempt")[1].splitlines()
                if line.startswith("| PointNav-v0 |")]
    assert len(attempts) == len(paths) + 3
    cpu = [line for line in attempts if "brax_ppo_point_nav_cpu/" in line]
    assert len(cpu) == 3 and all("| cost |" in line and "| 0/100 |" in line for line in cpu)
    assert (tmp_path / "point_nav" / "brax_curves.png").stat().st_size > 0
    doc = json.loads((tmp_path / "results.json").read_text())
    assert len(doc["brax_attempts"]["mppi_gym/PointNav-v0"]) == len(paths) + 3


@pytest.mark.parametrize("first_act_ms", [None, 295.6], ids=["old run", "new run"])
def test_rl_results_reports_the_first_act_apart_from_the_rest(tmp_path, first_act_ms):
    # An episode's p99 holds the run's first act (JIT compilation) when that act is among its
    # acts: the table takes p50 and p99 from the run's summary (first act left out) and shows
    # the first act on its own, or says that an old run did not record it.
    episode = {"agent": "mppi", "seed": 0, "is_success": True, "time_to_success": 1.0,
               "goal_distance": 0.1, "contact_count": 0.0, "control_effort": 0.2,
               "act_ms_p50": 10.0, "act_ms_p99": 295.6}
    if first_act_ms is not None:
        episode["first_act_ms"] = first_act_ms
    doc = {"complete": True, "stopped": None, "env_id": "mppi_gym/PointNav-v0",
           "env_kwargs": {}, "date": "2026-12-22", "machine": {"cpu": "cpu"}, "command": "c",
           "agents": [{"label": "mppi", "kind": "mppi", "spec": "mppi",
                       "settings": {"engine": "mujoco",
                                    "config": {"num_samples": 8, "horizon": 4}},
                       "summary": {"act_ms": {"p50": 10.5, "p99": 21.7}}}],
           "episodes": [episode]}
    (tmp_path / "point_nav").mkdir()
    (tmp_path / "point_nav" / "episodes.json").write_text(json.dumps(doc))
    assert _load("rl_results").main([str(tmp_path)]) == 0
    (row,) = [line for line in (tmp_path / "RESULTS.md").read_text().splitlines()
              if line.startswith("| mppi |")]
    first = "not recorded" if first_act_ms is None else "295.6"
    assert f"| {first} / 10.50 / 21.70 |" in row
    (result,) = json.loads((tmp_path / "results.json").read_text())["tasks"][
        "mppi_gym/PointNav-v0"]
    assert (result["first_act_ms"], result["act_ms_p99"]) == (first_act_ms, 21.7)


def test_scale_eval_steady_rate_leaves_out_the_workers_start():
    rate = _load("scale_eval").steady_rate
    # Two workers: the first two arrivals carry the start; then 4 episodes in 6 s.
    assert rate({"workers": 2, "arrivals_s": [5.0, 5.5, 7.0, 8.0, 10.0, 11.5]}) == 40.0
    assert rate({"workers": 1, "arrivals_s": [3.0, 1.0, 2.0]}) == 60.0  # sorted first
    assert rate({"workers": 2, "arrivals_s": [5.0, 6.0]}) is None  # nothing after the start
    assert rate(None) is None
