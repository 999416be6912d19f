"""``mppi-gym reproduce``: the paper's rows are the registry's, a quick run fills its row and
only it, a second invocation keeps it, imports take only runs with a row's settings, bad input
is one line, and the committed RESULTS.md is what the committed runs give."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import pytest

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.cli import main as cli_main
from mppi_gym.envs.registry import task_spec
from mppi_gym.paper import reproduce
from mppi_gym.paper import runs as paper_runs
from mppi_gym.paper.results import collect, markdown
from mppi_gym.paper.rows import COLUMNS, EXPERIMENTS, all_rows, find_rows

ROOT = Path(__file__).resolve().parents[1]
QUICK_ROW = "1_point_nav"


def lines_of(results: dict) -> dict[tuple[str, str], dict]:
    """(row key, engine) -> line, for every line of every row."""
    return {(r["key"], ln["engine"]): ln for e in results["experiments"] for r in e["rows"]
            for ln in r["lines"]}


def test_every_row_is_a_registered_world_with_options_it_accepts():
    rows = all_rows()
    assert len({r.key for r in rows}) == len(rows)
    assert sorted({r.experiment for r in rows}) == list(range(1, 9))
    assert {r.key for r in rows if r.agent == "fabrics"} == {
        "1_point_nav_fabrics", "1_point_nav_fabrics_30s", "2_panda_reach_fabrics",
        "2_panda_reach_fabrics_30s"}
    columns = {c for c, _ in COLUMNS}
    made = set()
    for row in rows:
        task_spec(row.env_id)
        assert set(row.paper) <= columns and set(row.metrics) <= columns - {"time"}
        for engine in ("mujoco", "warp"):
            kwargs = dict(row.run_for(engine).env_kwargs)
            key = (row.env_id, json.dumps(kwargs, sort_keys=True))
            if key not in made:
                made.add(key)
                gym.make(row.env_id, **kwargs).close()  # raises on an option the task lacks
    assert [r.key for r in find_rows("5")] == [f"5_objects_{o}{g}" for o in "ABCDE"
                                               for g in range(3)]


def test_settings_resolve_per_engine_and_quick():
    (pick,) = find_rows("3")
    cpu = paper_runs.resolve_settings(pick, "mujoco")
    gpu = paper_runs.resolve_settings(pick, "warp")
    assert (cpu.samples, cpu.seed, cpu.episodes, cpu.env_kwargs) == (
        256, 0, 10, {"max_episode_steps": 375})
    assert (gpu.samples, gpu.seed, gpu.episodes, gpu.env_kwargs) == (1024, 1000, 10, {})
    quick = paper_runs.resolve_settings(pick, "mujoco", quick=True)
    assert (quick.samples, quick.episodes, quick.env_kwargs["max_episode_steps"]) == (16, 2, 30)
    k = paper_runs.resolve_settings(pick, "warp", samples=64)
    assert k.file_name == "3_mobile_pick_place_warp_k64.json"
    assert gpu.file_name == "3_mobile_pick_place_warp.json"
    (fabrics,) = find_rows("1_point_nav_fabrics")
    assert paper_runs.resolve_settings(fabrics, "warp", samples=64).file_name == (
        "1_point_nav_fabrics_fabrics.json")  # fabrics has no engine and no K


@pytest.fixture(scope="module")
def quick_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("quick")
    code = cli_main(["reproduce", "--quick", "--only", QUICK_ROW, "--engine", "mujoco",
                           "--out", str(out)])
    assert code == 0
    return out


def test_quick_fills_its_row_and_says_not_run_for_every_other(quick_out):
    results = json.loads((quick_out / "results.json").read_text())
    assert results["quick"] is True
    lines = lines_of(results)
    assert lines[(QUICK_ROW, "mujoco")]["status"] == "run"
    others = {k: ln["status"] for k, ln in lines.items() if k != (QUICK_ROW, "mujoco")}
    assert others and set(others.values()) == {"not run"}
    assert len({k[0] for k in lines}) == len(all_rows())  # no row dropped
    run = json.loads((quick_out / "runs" / f"{QUICK_ROW}_mujoco.json").read_text())
    assert run["complete"] is True and [e["seed"] for e in run["episodes"]] == [0, 1]
    assert run["config"]["num_samples"] == 16 and run["env_kwargs"] == {"max_episode_steps": 30}
    assert run["paper_row"]["settings"]["samples"] == 16
    assert run["paper_row"]["source"]["kind"] == "run" and run["machine"]["cores"] >= 1
    assert run["command"] == (f"mppi-gym reproduce --quick --only {QUICK_ROW} --engine mujoco "
                              f"--out {quick_out}")
    text = (quick_out / "RESULTS.md").read_text()
    assert f"runs/{QUICK_ROW}_mujoco.json" in text and "not run" in text
    assert "--quick" in text and "2.7 s" in text  # the paper's number beside ours


def test_a_second_invocation_keeps_the_row_and_a_stale_one_is_made_again(quick_out, tmp_path,
                                                                       monkeypatch):
    out = tmp_path / "copy"
    shutil.copytree(quick_out, out)
    path = out / "runs" / f"{QUICK_ROW}_mujoco.json"
    before = path.read_text()

    def fail(*args, **kwargs):
        raise AssertionError("run_episodes was called")

    monkeypatch.setattr("mppi_gym.evaluation.run_episodes", fail)
    assert cli_main(["reproduce", "--quick", "--only", QUICK_ROW, "--engine", "mujoco",
                           "--out", str(out)]) == 0
    assert path.read_text() == before
    with pytest.raises(AssertionError, match="run_episodes was called"):
        cli_main(["reproduce", "--quick", "--only", QUICK_ROW, "--engine", "mujoco", "--out",
                        str(out), "--force"])
    stale = json.loads(before)
    stale["config"]["num_samples"] = 17
    path.write_text(json.dumps(stale))
    results = reproduce.write_tables(out, quick=True)
    line = lines_of(results)[(QUICK_ROW, "mujoco")]
    assert line["status"] == "stale" and "K 17 != 16" in line["reasons"]
    with pytest.raises(AssertionError, match="run_episodes was called"):
        cli_main(["reproduce", "--quick", "--only", QUICK_ROW, "--engine", "mujoco", "--out",
                        str(out)])


def test_a_run_of_another_mujoco_generation_is_made_again_and_its_row_says_which(
        quick_out, tmp_path, monkeypatch):
    """A run simulated by MuJoCo 3.x is not this install's physics: reproduce makes it again;
    until then the tables keep it, its machine column naming the version."""
    out = tmp_path / "copy"
    shutil.copytree(quick_out, out)
    path = out / "runs" / f"{QUICK_ROW}_mujoco.json"
    old = json.loads(path.read_text())
    old["machine"]["versions"]["mujoco"] = "3.17.0"
    path.write_text(json.dumps(old))
    s = paper_runs.resolve_settings(find_rows(QUICK_ROW)[0], "mujoco", quick=True)
    assert paper_runs.check_record(old, s) == []
    _, reasons = paper_runs.existing_run(out, s)
    assert reasons and reasons[-1].startswith("made with mujoco 3.17.0, this is ")

    line = lines_of(reproduce.write_tables(out, quick=True))[(QUICK_ROW, "mujoco")]
    assert line["status"] == "run" and line["machine"].endswith("; mujoco 3.17.0")

    def fail(*args, **kwargs):
        raise AssertionError("run_episodes was called")

    monkeypatch.setattr("mppi_gym.evaluation.run_episodes", fail)
    with pytest.raises(AssertionError, match="run_episodes was called"):
        cli_main(["reproduce", "--quick", "--only", QUICK_ROW, "--engine", "mujoco", "--out",
                  str(out)])


def test_the_tables_are_the_same_for_the_same_runs(quick_out, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(quick_out, out)
    first = (out / "RESULTS.md").read_text(), (out / "results.json").read_text()
    assert cli_main(["reproduce", "--report", "--quick", "--out", str(out)]) == 0
    assert ((out / "RESULTS.md").read_text(), (out / "results.json").read_text()) == first


def test_import_takes_a_run_with_the_rows_settings(tmp_path):
    source = ROOT / "benchmarks" / "cpu" / "objects_mujoco_kdefault.json"
    written = paper_runs.import_file(source, tmp_path)
    assert len(written) == 15
    doc = json.loads((tmp_path / "runs" / "5_objects_B1_mujoco.json").read_text())
    assert doc["paper_row"]["source"]["path"] == "benchmarks/cpu/objects_mujoco_kdefault.json"
    assert doc["paper_row"]["source"]["index"] == 4 and doc["machine"]["cpu"]
    results = collect(tmp_path)
    (exp5,) = [e for e in results["experiments"] if e["number"] == 5]
    group_b = next(g for g in exp5["groups"] if g["name"] == "object B")
    pooled = next(ln for ln in group_b["lines"] if ln["engine"] == "mujoco")["metrics"]
    assert (pooled["successes"], pooled["episodes"]) == (29, 30)
    with pytest.raises(paper_runs.ImportRefused, match="already holds a run"):
        paper_runs.import_file(source, tmp_path)


def test_import_refuses_a_run_with_other_settings_and_writes_nothing(tmp_path, capsys):
    source = ROOT / "benchmarks" / "cpu" / "panda_reach_mujoco_kdefault.json"
    with pytest.raises(paper_runs.ImportRefused,
                       match=r"not a run of row 2_panda_reach .*K 128 != 512; T 8 != 10"):
        paper_runs.import_file(source, tmp_path)
    assert not (tmp_path / "runs").exists()
    record = json.loads((ROOT / "benchmarks" / "cpu" / "point_nav_after_issue10.json")
                        .read_text())
    record.update(complete=False, episodes=record["episodes"][:3])
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps(record))
    code = cli_main(["reproduce", "--import", str(source), "--import", str(partial),
                           "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 2 and "K 128 != 512" in errors[0]
    assert "incomplete" in errors[1] and "3 episodes, seeds 0-2" in errors[1]
    refused = json.loads((tmp_path / "out" / "refused.json").read_text())["refused"]
    assert {r["row"] for r in refused} == {"1_point_nav", "2_panda_reach"}
    text = (tmp_path / "out" / "RESULTS.md").read_text()
    assert "panda_reach_mujoco_kdefault.json" in text and "refused" in text


def test_import_with_dry_run_checks_and_writes_nothing(tmp_path, capsys):
    source = ROOT / "benchmarks" / "cpu" / "omni_push_box_A_mujoco.json"
    out = tmp_path / "out"
    assert cli_main(["reproduce", "--import", str(source), "--dry-run", "--out", str(out)]) == 0
    assert "would import" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())
    stale = json.loads(source.read_text())
    stale["config"]["num_samples"] += 1
    (tmp_path / "stale.json").write_text(json.dumps(stale))
    assert cli_main(["reproduce", "--import", str(tmp_path / "stale.json"), "--dry-run",
                           "--out", str(out)]) == 2
    assert "error: cannot import" in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_import_refuses_a_run_made_with_other_cost_weights(tmp_path):
    # OmniPushBox gained its goal term (w_g) after runs with w_g = 0 were committed: their MPPI
    # and engine settings are the same as the new runs', so only the weights tell them apart.
    record = json.loads((ROOT / "benchmarks" / "cpu" / "omni_push_box_A_mujoco.json")
                        .read_text())
    weights = paper_runs.task_weights(record["env_id"], record["env_kwargs"])
    assert weights["outside_goal"] > 0
    record["cost_weights"] = dict(weights, outside_goal=0.0)
    stale = tmp_path / "stale.json"
    stale.write_text(json.dumps(record))
    with pytest.raises(paper_runs.ImportRefused,
                       match=r"cost weight outside_goal 0.0 != 2.0 \(the task's now\)"):
        paper_runs.import_file(stale, tmp_path / "out")
    assert not (tmp_path / "out" / "runs").exists()
    record["cost_weights"] = weights
    stale.write_text(json.dumps(record))
    assert len(paper_runs.import_file(stale, tmp_path / "out")) == 1


@pytest.mark.parametrize(("argv", "message"), [
    (["--only", "9_nothing"], "error: unknown row '9_nothing'; rows are experiment numbers"),
    (["--quick", "--out", str(reproduce.DEFAULT_OUT)], "error: --quick never writes to"),
    (["--report", "--import", "x.json"], "error: --report writes the tables only"),
])
def test_bad_input_fails_in_one_line(argv, message, capsys, monkeypatch):
    monkeypatch.setattr("mppi_gym.evaluation.run_episodes", None)  # nothing may run
    assert cli_main(["reproduce", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(message)


def test_an_unknown_engine_fails_in_one_line(capsys):
    with pytest.raises(SystemExit) as stop:
        cli_main(["reproduce", "--engine", "bullet"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: argument --engine: invalid choice")
    assert cli_main(["reproduce", "--only", "nope"]) == 2  # scripts/reproduce_paper.py's too
    assert capsys.readouterr().err.startswith("error: unknown row 'nope'")


def test_the_committed_results_are_what_the_committed_runs_give():
    out = reproduce.DEFAULT_OUT
    if not (out / "RESULTS.md").exists():
        pytest.skip("no committed benchmarks/paper")
    refused = (json.loads((out / "refused.json").read_text())["refused"]
               if (out / "refused.json").exists() else [])
    results = collect(out, refused)
    assert markdown(results, reproduce.HEADER_COMMAND) == (out / "RESULTS.md").read_text()
    assert len(EXPERIMENTS) == 8
