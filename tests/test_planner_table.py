"""The planner sweep (mppi_gym.evaluate.planner_table, planner_results): its cells run through
``mppi-gym eval``, a finished cell is not run again, and RESULTS.md says what the cells'
reports hold."""

from __future__ import annotations

import json
from pathlib import Path

import mppi_gym
from mppi_gym.cli import main
from mppi_gym.envs import TASKS
from mppi_gym.evaluate.planner_results import load_results, results_markdown, write_results
from mppi_gym.evaluate.planner_table import (
    FIRST_SEED,
    Cell,
    eval_argv,
    is_done,
    run_dir,
    run_sweep,
    sweep_cells,
)
from mppi_gym.planners import PLANNERS

TINY = ["--samples", "16", "--horizon", "4", "--env-kwarg", "max_episode_steps=5"]


def test_the_sweep_covers_every_task_and_planner_and_the_risk_variants():
    cells = sweep_cells()
    assert {c.env_id for c in cells if c.planners[:len(PLANNERS)] == tuple(PLANNERS)} == {
        t.id for t in TASKS}
    risk = {c.key: c for c in cells if c.risk}
    assert set(risk) == {"PandaPushObjects_E", "OmniPushBox_B", "MobilePickPlace"}
    assert risk["PandaPushObjects_E"].planners == ("mppi", "risk", "risk-kv")
    assert risk["MobilePickPlace"].planners == (*PLANNERS, "risk-kv")
    argv = eval_argv(risk["OmniPushBox_B"], "risk", Path("out"))
    assert argv[:10] == ["eval", "mppi_gym/OmniPushBox-v0", "--agent", "risk", "--engine",
                         "mujoco", "--episodes", "10", "--seed", str(FIRST_SEED)]
    # The task's K 300 is no multiple of its 8 variants: risk-aware MPPI gets 38 x 8.
    assert "start=B" in argv and "--no-plots" in argv and argv[12:14] == ["--samples", "304"]
    assert "--samples" not in eval_argv(risk["OmniPushBox_B"], "mppi", Path("out"))
    # At MPPI's number of sequences: K x V rollouts, of the sweep's K where it sets one.
    equal = eval_argv(risk["OmniPushBox_B"], "risk-kv", Path("out"))
    assert equal[2:4] == ["--agent", "risk"] and equal[12:14] == ["--samples", "2400"]
    device = eval_argv(risk["OmniPushBox_B"], "risk-kv", Path("out"),
                       extra=["--engine", "warp", "--samples", "1024"])
    assert device[4:6] == ["--engine", "warp"] and device.count("--engine") == 1
    assert device.count("--samples") == 1 and device[12:14] == ["--samples", "8192"]
    plain = eval_argv(risk["OmniPushBox_B"], "mppi", Path("out"),
                      extra=["--engine", "warp", "--samples", "1024"])
    assert plain[4:6] == ["--engine", "warp"] and plain[-6:-4] == ["--samples", "1024"]


def test_a_tiny_sweep_resumes_and_its_table_is_its_reports(tmp_path):
    # One PointNav cell, MPPI against risk-aware MPPI, one short episode each at a small K.
    cell = Cell("PointNav", "mppi_gym/PointNav-v0", {}, ("mppi", "risk", "risk-kv"), risk=True)
    ran: list[list[str]] = []

    def run(argv):
        ran.append(list(argv))
        return main(list(argv))

    made = run_sweep(tmp_path, [cell], episodes=1, extra=TINY, run=run, log=lambda _: None)
    assert [(p, code) for _, p, code in made] == [("mppi", 0), ("risk", 0), ("risk-kv", 0)]
    assert run_sweep(tmp_path, [cell], episodes=1, extra=TINY, run=run,
                     log=lambda _: None) == []  # both complete: nothing runs again
    report = run_dir(tmp_path, cell, "mppi") / "episodes.json"
    assert not is_done(report, eval_argv(cell, "mppi", report.parent, episodes=1))  # other K
    # A run whose planner settings are no longer the planner's defaults is run again.
    risk = run_dir(tmp_path, cell, "risk") / "episodes.json"
    argv = eval_argv(cell, "risk", risk.parent, episodes=1, extra=TINY)
    assert is_done(risk, argv)
    doc = json.loads(risk.read_text())
    doc["agents"][0]["settings"]["planner"]["settings"]["alpha"] = 0.5  # not the default
    risk.write_text(json.dumps(doc))
    assert not is_done(risk, argv)
    assert "(old settings)" in results_markdown(load_results(tmp_path), [cell], "the test")
    assert [p for _, p, _ in run_sweep(tmp_path, [cell], episodes=1, extra=TINY, run=run,
                                       log=lambda _: None)] == ["risk"]
    assert len(ran) == 4

    other = Cell("PandaReach", "mppi_gym/PandaReach-v0", {}, ("mppi", "risk"))
    text = write_results(tmp_path, [cell, other], "the test").read_text()
    cells, failures = [], []
    variants = mppi_gym.make_task(cell.env_id).mppi.num_variants
    for planner, k in (("mppi", 16), ("risk", 16), ("risk-kv", 16 * variants)):
        doc = json.loads((run_dir(tmp_path, cell, planner) / "episodes.json").read_text())
        (agent,) = doc["agents"]
        (episode,) = doc["episodes"]
        assert episode["seed"] == FIRST_SEED and agent["settings"]["config"]["num_samples"] == k
        won = int(episode["is_success"])
        tts = f"{episode['time_to_success']:.2f} s" if won else "-"
        act = f"{agent['summary']['act_ms']['p50']:.1f} ms"
        if planner != "risk-kv":
            cells.append(f"{won}/1, {tts}, {act}")
        failures.append(f"| PointNav | {planner} | {k} | {won}/1 | {1 - won}/1 "
                        f"({100 * (1 - won)} %) | {tts} | {act} |")
    lines = text.splitlines()
    assert f"| PointNav | {cells[0]} | {cells[1]} |" in lines
    assert "| PandaReach | not run | not run |" in lines
    assert all(row in lines for row in failures)
    assert "PointNav K 16 T 4" in text and "seeds run: 9000-9000" in text
    assert text == results_markdown(load_results(tmp_path), [cell, other], "the test")


def test_a_stopped_run_says_so_in_both_tables():
    from mppi_gym.evaluate.planner_results import CellResult

    cell = Cell("PointNav", "mppi_gym/PointNav-v0", {}, ("mppi", "risk"), risk=True)
    stopped = CellResult(key="PointNav", planner="risk", env_id=cell.env_id, env_kwargs={},
                         episodes=5, successes=0, time_to_success=None, act_ms=30.0,
                         seeds=(9000, 9004), samples=1024, horizon=12, machine="x",
                         complete=False)
    text = results_markdown([stopped], [cell], "the test")
    assert "| PointNav | not run | 0/5, -, 30.0 ms (stopped) |" in text.splitlines()
    assert "| PointNav | risk | 1024 | 0/5 (stopped) | 5/5 (100 %) | - | 30.0 ms |" in text


def test_a_table_of_runs_on_two_machines_says_which_ran_where():
    from mppi_gym.evaluate.planner_results import CellResult

    cells = [Cell(key, f"mppi_gym/{key}-v0", {}, ("mppi",)) for key in ("PointNav", "PandaPush")]
    runs = [CellResult(key=c.key, planner="mppi", env_id=c.env_id, env_kwargs={}, episodes=2,
                       successes=2, time_to_success=1.0, act_ms=5.0, seeds=(9000, 9001),
                       samples=64, horizon=8, machine=gpu, complete=True)
            for c, gpu in zip(cells, ("GPU A", "GPU B"), strict=True)]
    text = results_markdown(runs, cells, "the test")
    assert "Machine per task: PointNav GPU A; PandaPush GPU B." in text.splitlines()
    assert "Machine per task" not in results_markdown(runs[:1], cells, "the test")
