"""The one CLI: list, run (with JSON written after every episode), and its errors: each
mistake in the arguments is one line and exit status 2, before any episode runs."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import sys
from pathlib import Path

import pytest

from mppi_gym.agents import MPPIConfig
from mppi_gym.cli import build_parser, main
from mppi_gym.evaluation import episode_differences
from mppi_gym.reports.report import check_output_path
from mppi_gym.tasks.panda_push import PushWeights

POINT_NAV = ["run", "mppi_gym/PointNav-v0", "--engine", "mujoco"]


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
    assert report["complete"] is True and report["stopped"] is None


# Episodes of five steps with a small planner: what the report does, not how MPPI does.
SHORT = [*POINT_NAV, "--samples", "16", "--horizon", "4", "--env-kwarg", "max_episode_steps=5"]


def stop_at_episode(monkeypatch, n: int, error: BaseException, path: Path) -> list[int]:
    """Episode ``n`` (1-based) raises ``error``; the list returned gets, before each episode,
    how many episodes the report on disk holds."""
    import mppi_gym.evaluation

    real, on_disk = mppi_gym.evaluation.run_episode, []

    def run_episode(env, policy, seed):
        on_disk.append(len(json.loads(path.read_text())["episodes"]))
        if len(on_disk) == n:
            raise error
        return real(env, policy, seed)

    monkeypatch.setattr(mppi_gym.evaluation, "run_episode", run_episode)
    return on_disk


def test_an_interrupted_run_keeps_the_finished_episodes(tmp_path, capsys, monkeypatch):
    path = tmp_path / "run.json"
    on_disk = stop_at_episode(monkeypatch, 3, KeyboardInterrupt(), path)
    assert main([*SHORT, "--episodes", "5", "--json", str(path)]) == 130
    assert on_disk == [0, 1, 2]  # the report is rewritten after every episode
    report = json.loads(path.read_text())
    assert report["complete"] is False and report["stopped"] == "KeyboardInterrupt"
    assert [e["seed"] for e in report["episodes"]] == [0, 1]
    assert report["summary"]["episodes"] == 2 and report["env_kwargs"] == {"max_episode_steps": 5}
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert f"stopped (KeyboardInterrupt) after 2 of 5 episodes; {path} holds them" in captured.err
    assert "successes" in captured.out  # the table of the two that finished


def test_an_error_mid_run_keeps_the_finished_episodes_and_its_traceback(tmp_path, capsys,
                                                                       monkeypatch):
    path = tmp_path / "run.json"
    stop_at_episode(monkeypatch, 2, ZeroDivisionError("a bug"), path)
    with pytest.raises(ZeroDivisionError, match="a bug"):  # not a user error: raised on
        main([*SHORT, "--episodes", "3", "--seed", "4", "--json", str(path)])
    report = json.loads(path.read_text())
    assert report["complete"] is False and report["stopped"] == "ZeroDivisionError: a bug"
    assert [e["seed"] for e in report["episodes"]] == [4]
    assert "stopped (ZeroDivisionError: a bug) after 1 of 3 episodes" in capsys.readouterr().err


def user_error(capsys, argv) -> str:
    """Run the CLI on ``argv`` expecting a user error: exit status 2 and one line
    ``error: ...`` on stderr, no traceback. Returns that line."""
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's errors leave parse_args as SystemExit(2)
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


@pytest.fixture
def no_warp(monkeypatch):
    """As where the gpu extra is not installed: importing warp or mujoco_warp fails."""
    for name in list(sys.modules):
        if name.partition(".")[0] in ("warp", "mujoco_warp") or name.startswith(
                "mppi_gym.engines.warp"):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "warp", None)
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "mppi_gym/Nope-v0"], "unknown task id 'mppi_gym/Nope-v0'"),
        ([*POINT_NAV, "--samples", "0"], "num_samples (K) must be >= 1"),
        ([*POINT_NAV, "--horizon", "0"], "horizon (T) must be >= 1"),
        ([*POINT_NAV, "--seed", "-1"], "argument --seed: must be >= 0, got -1"),
        ([*POINT_NAV, "--episodes", "0"], "argument --episodes: must be >= 1, got 0"),
        ([*POINT_NAV, "--episodes", "x"], "argument --episodes: expected an integer, got 'x'"),
        (["run", "mppi_gym/PointNav-v0", "--engine", "physx"], "invalid choice: 'physx'"),
        ([*POINT_NAV, "--engine-option", "nthreads=2"],
         "MujocoSettings has no field 'nthreads'; valid fields: nthread"),
        ([*POINT_NAV, "--engine-option", "nthread=many"], "cannot read 'many'"),
        ([*POINT_NAV, "--engine-option", "nthread"], "'nthread' is not KEY=VALUE"),
        ([*POINT_NAV, "--planner-option", "substep=1"],
         "--planner-option: PlannerSettings has no field 'substep'; valid fields: options"),
        ([*POINT_NAV, "--planner-option", "substeps.x=1"],
         "PlannerSettings.substeps is not a mapping, so it takes substeps=VALUE"),
        ([*POINT_NAV, "--planner-option", "options.=4"],
         "'options.=4' names no entry of PlannerSettings.options: write options.NAME=VALUE"),
        ([*POINT_NAV, "--planner-option", "options.iteration=4"],
         "'iteration' is not a field of mujoco.MjOption"),
        ([*POINT_NAV, "--planner-option", "substeps=0"],
         "PlannerSettings.substeps must be a positive int or None, got 0"),
        (["run", "mppi_gym/PandaPush-v0", "--env-kwarg", "goal_pose"],
         "--env-kwarg wants KEY=VALUE"),
        (["run", "mppi_gym/PandaPush-v0", "--env-kwarg", "goal_pose=7"],
         "goal_pose must be one of"),
        ([*POINT_NAV, "--env-kwarg", "goal_distance=-1"], "goal_distance must be > 0, got -1"),
        ([*POINT_NAV, "--env-kwarg", "colour=1"], "has no option 'colour'"),
        (["bench", "--no-push", "--json", "."], "argument --json: cannot write '.': it is a "
                                                "directory"),
        (["profile", "--json", ""], "argument --json: cannot write '': it is a directory"),
    ],
)
def test_user_errors_are_one_line_and_status_2(capsys, argv, message):
    assert message in user_error(capsys, argv)


def test_output_paths_are_checked_before_anything_runs(tmp_path, capsys, monkeypatch):
    import mppi_gym.evaluation

    def never(*args, **kwargs):
        raise AssertionError("an episode ran before the output path was checked")

    monkeypatch.setattr(mppi_gym.evaluation, "run_episode", never)
    (tmp_path / "file").write_text("")
    for path, why in [(tmp_path, "it is a directory"),
                      (tmp_path / "file" / "run.json", "is a file, not a directory"),
                      (tmp_path / "file" / "deeper" / "run.json", "is a file, not a directory"),
                      (Path(os.devnull), "it is not a regular file")]:
        line = user_error(capsys, [*POINT_NAV, "--json", str(path)])
        assert f"cannot write '{path}'" in line and why in line
    # A folder that is not there yet is made when the report is written.
    assert check_output_path(tmp_path / "new" / "dir" / "run.json") == (
        tmp_path / "new" / "dir" / "run.json")
    assert not (tmp_path / "new").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into read-only folders")
def test_an_unwritable_folder_is_refused(tmp_path, capsys):
    folder = tmp_path / "locked"
    folder.mkdir(mode=0o500)
    line = user_error(capsys, [*POINT_NAV, "--json", str(folder / "run.json")])
    assert f"directory {folder} is not writable" in line


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_a_folder_nothing_can_be_made_in_is_refused_even_for_root(capsys):
    # os.access says root may write into /proc; making a file there fails for everyone.
    line = user_error(capsys, [*SHORT, "--json", "/proc/run.json"])
    assert line.startswith("error: argument --json: cannot write '/proc/run.json': "
                           "directory /proc is not writable"), line
    assert not list(Path.cwd().glob(".mppi_gym_probe_*"))


def test_a_report_the_system_refuses_mid_run_is_one_error_line(tmp_path, capsys, monkeypatch):
    import mppi_gym.evaluation

    folder = tmp_path / "out"
    path = folder / "run.json"
    real, calls = mppi_gym.evaluation.run_episode, []

    def run_episode(env, policy, seed):
        calls.append(seed)
        if len(calls) == 2:  # the folder turns into a file: the next rewrite must fail
            for f in folder.iterdir():
                f.unlink()
            folder.rmdir()
            folder.write_text("")
        return real(env, policy, seed)

    monkeypatch.setattr(mppi_gym.evaluation, "run_episode", run_episode)
    assert main([*SHORT, "--episodes", "3", "--json", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith(
        f"error: cannot write '{path}': ") and "(after 2 of 3 episodes)" in err


def test_an_option_checked_only_at_reset_fails_before_the_planner_is_built(capsys,
                                                                          monkeypatch):
    from mppi_gym.tasks.point_nav import PointNavTask

    def crowded(self, model, rng):  # what PointNav says when its options leave no room
        raise RuntimeError("could not place the obstacles; widen lateral_spread or shrink "
                           "radius_range")

    monkeypatch.setattr(PointNavTask, "sample_episode", crowded)
    line = user_error(capsys, [*POINT_NAV, "--seed", "3"])
    assert line == ("error: mppi_gym/PointNav-v0: reset(seed=3) failed with these options: "
                    "could not place the obstacles; widen lateral_spread or shrink radius_range")


def test_a_missing_engine_package_is_a_user_error(capsys, no_warp, tmp_path):
    line = user_error(capsys, ["run", "mppi_gym/PointNav-v0", "--engine", "warp"])
    assert "pip install 'mppi_gym[gpu]'" in line and "not installed" in line
    line = user_error(capsys, ["profile", "--env", "mppi_gym/PointNav-v0",
                               "--json", str(tmp_path / "p.json")])
    assert "pip install 'mppi_gym[gpu]'" in line
    line = user_error(capsys, ["bench", "--engines", "warp", "--json", str(tmp_path / "b.json")])
    assert "engines ['warp'] are not installed here" in line
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("module", ["mppi_gym.engines.mjx", "mppi_gym.agents.brax_env"])
def test_importing_mjx_without_warp_prints_nothing_on_stdout(module):
    # mujoco.mjx print()s "Failed to import warp" where warp is missing; stdout is a command's
    # result (eval --json), so that goes to stderr. A fresh interpreter: MJX prints only once.
    import importlib.util
    import subprocess

    if module.endswith("brax_env") and importlib.util.find_spec("brax") is None:
        pytest.skip("brax is not installed")
    code = ("import sys; sys.modules['warp'] = None; sys.modules['mujoco_warp'] = None; "
            f"import {module}")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout == ""
    assert "Failed to import warp" in out.stderr  # said, on stderr


def test_env_kwargs_reach_the_env(tmp_path):
    path = tmp_path / "push.json"
    assert main(["run", "mppi_gym/PandaPush-v0", "--episodes", "1", "--samples", "16",
                 "--env-kwarg", "goal_pose=2", "--env-kwarg", "success_cost=5.0",
                 "--engine", "mujoco", "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    assert report["env_kwargs"] == {"goal_pose": 2, "success_cost": 5.0}
    assert report["planner_model"]["substeps"] == 2  # the task's own
    assert report["cost_weights"] == dataclasses.asdict(PushWeights())  # the task's defaults
    # A success threshold of 5.0 is met as soon as the block settles.
    assert report["episodes"][0]["is_success"]


def test_planner_options_reach_the_planners_copies_and_the_report(tmp_path):
    path = tmp_path / "push.json"
    assert main(["run", "mppi_gym/PandaPush-v0", "--episodes", "1", "--samples", "16",
                 "--env-kwarg", "max_episode_steps=3", "--planner-option", "substeps=1",
                 "--engine", "mujoco", "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    assert report["planner_model"] == {"options": {"iterations": 10, "ls_iterations": 10},
                                       "compiler": {"fusestatic": True}, "substeps": 1}
    # one entry of a mapping over the task's others
    assert main(["run", "mppi_gym/PandaPush-v0", "--episodes", "1", "--samples", "16",
                 "--env-kwarg", "max_episode_steps=3", "--planner-option", "options.iterations=4",
                 "--planner-option", "options.tolerance=1e-6", "--engine", "mujoco",
                 "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    assert report["planner_model"]["options"] == {"iterations": 4, "ls_iterations": 10,
                                                  "tolerance": 1e-6}


def test_point_nav_runs_give_the_committed_results(tmp_path):
    """`mppi-gym run` on seeds 0.. reproduces the committed reference episode for episode
    (benchmarks/point_nav_cpu.json, 100 episodes; the first three here), to a tolerance.

    The reference was made on another CPU, and floating point differs between CPUs (XLA and
    MuJoCo pick other vector code, so sums round differently): a reference from elsewhere can
    only agree to a tolerance, while on one machine a run replays bit for bit (checked here
    too). Emulating other CPUs here with
    XLA_FLAGS=--xla_cpu_max_isa=AVX or SSE4_2 moved the metrics of seeds 0-9 by at most 2e-7
    relative and no step count; rtol 1e-4 leaves 500 times that, and still sees a 0.1 % change.
    """
    reference = json.loads((Path(__file__).parents[1] / "benchmarks" / "point_nav_cpu.json")
                           .read_text())
    path = tmp_path / "run.json"
    assert main(["run", "mppi_gym/PointNav-v0", "--episodes", "3", "--seed", "0",
                 "--engine", "mujoco", "--json", str(path)]) == 0
    run = json.loads(path.read_text())
    # The same settings; a field added since the reference was made must hold its default.
    added = {k: v for k, v in run["config"].items() if k not in reference["config"]}
    defaults = dataclasses.asdict(MPPIConfig())
    assert {k: run["config"][k] for k in reference["config"]} == reference["config"]
    assert all(defaults[k] == v for k, v in added.items()), added
    # Episode fields added since the reference (the world's instability flag) must say that
    # nothing new happened; every field the reference has must agree.
    known = set(reference["episodes"][0])
    extra = {k: e[k] for e in run["episodes"] for k in e if k not in known}
    assert set(extra) <= {"unstable"} and not any(extra.values()), extra
    same_fields = [{k: v for k, v in e.items() if k in known} for e in run["episodes"]]
    assert episode_differences(reference["episodes"][:3], same_fields, rtol=1e-4,
                               atol=1e-9) == []
    # The comparison is sharp: one changed result is found.
    changed = [dict(same_fields[0], path_length=same_fields[0]["path_length"] * 1.001)]
    assert episode_differences(reference["episodes"][:1], changed, rtol=1e-4, atol=1e-9) != []
    # On this machine the same seed replays to the last bit.
    again = tmp_path / "again.json"
    assert main(["run", "mppi_gym/PointNav-v0", "--episodes", "1", "--seed", "0",
                 "--engine", "mujoco", "--json", str(again)]) == 0
    replay = json.loads(again.read_text())["episodes"]
    assert episode_differences(run["episodes"][:1], replay, rtol=0.0, atol=0.0) == []


def test_the_shared_options_are_declared_once_and_reach_every_planning_command():
    # K, T, the engine and the planner's options are spelt and typed alike everywhere: one
    # group (mppi_gym.cli_args), which serve, view, eval and compare take like run.
    package = Path(__file__).resolve().parents[1] / "mppi_gym"
    declared = sorted(str(p.relative_to(package)) for p in package.rglob("*.py")
                      if re.search(r"add_argument\(\s*\"--(samples|k|horizon|engine-option|"
                                   r"planner-setting|planner-option|env-kwarg)\"",
                                   p.read_text()))
    # bench sweeps several engines, so its --engine-option is ENGINE.KEY=VALUE, and its
    # --horizon is the T of its --model scenes: options of its own under the same names.
    assert declared == ["bench/commands.py", "cli_args.py"]
    parser = build_parser()
    for argv in (["serve", POINT_NAV[1]], ["view", POINT_NAV[1]], ["run", POINT_NAV[1]]):
        args = parser.parse_args([*argv, "--planner", "cem", "--planner-setting",
                                  "elite_fraction=0.2", "--engine-option", "nthread=1",
                                  "--k", "8"])
        assert (args.planner, args.planner_setting, args.engine_option, args.samples) == (
            "cem", ["elite_fraction=0.2"], ["nthread=1"], 8)
    args = parser.parse_args(["compare", POINT_NAV[1], "--agents", "mppi,cem", "--out", "o",
                              "--planner-option", "substeps=1", "--samples", "8"])
    assert (args.planner_option, args.samples) == (["substeps=1"], 8)
    assert parser.parse_args(["profile", "--json", "p.json"]).samples == 1024
