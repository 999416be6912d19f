"""``mppi-gym bench``: rows and provenance in the JSON, the equivalence check (which must catch
broken engines), option parsing, reports, timing, scenes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from mppi_gym.bench.equivalence import (
    TOLERANCE,
    check_engine,
    compare,
    paired_controls,
    random_controls,
)
from mppi_gym.bench.scenes import file_scene, push_scene, push_spec
from mppi_gym.bench.timing import memory_probe, stats_ms
from mppi_gym.bench.variants import EngineVariant
from mppi_gym.cli import main
from mppi_gym.engines import Trajectory, engine_class, make_engine
from mppi_gym.reports.provenance import PACKAGES, machine_info
from mppi_gym.reports.report import IncrementalReport, write_report
from mppi_gym.settings import MujocoSettings, WarpSettings

# Two motor-driven links without contacts: MJX on a CPU compiles it in seconds, not minutes.
ARM_XML = """
<mujoco model="arm2">
  <option timestep="0.01"/>
  <worldbody>
    <body name="l1">
      <joint name="j1" axis="0 1 0" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" contype="0" conaffinity="0"/>
      <body name="l2" pos="0.3 0 0">
        <joint name="j2" axis="0 1 0" damping="0.1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" contype="0" conaffinity="0"/>
        <site name="tip" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" ctrlrange="-1 1"/>
    <motor joint="j2" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <framepos name="tip" objtype="site" objname="tip"/>
  </sensor>
  <keyframe>
    <key qpos="0.3 -0.5"/>
  </keyframe>
</mujoco>
"""


def _bench(tmp_path, *argv: str) -> tuple[int, dict]:
    path = tmp_path / "bench.json"
    code = main(["bench", *argv, "--warmup", "0", "--json", str(path)])
    return code, json.loads(path.read_text())


def _warp_engine_or_skip() -> None:
    pytest.importorskip("warp", reason="warp-lang is not installed")
    pytest.importorskip("mujoco_warp", reason="mujoco-warp is not installed")
    assert engine_class("warp").Settings is WarpSettings


# --------------------------------------------------------------------------- the command


def test_bench_writes_provenance_and_one_row_per_scene_engine_and_k(tmp_path, capsys):
    code, doc = _bench(tmp_path, "--engines", "mujoco", "--ks", "4,6", "--repeats", "2")
    assert code == 0
    assert doc["command"].startswith("mppi-gym bench --engines mujoco --ks 4,6")
    machine = doc["machine"]
    assert machine["cores"] >= 1 and machine["cpu"] and "gpu" in machine
    assert set(PACKAGES) <= set(machine["versions"]) and machine["python"]
    assert doc["engines"] == ["mujoco"] and doc["agent"] == []
    assert doc["scenes"][0]["source"] == "mppi_gym/assets/bench/capsule_arm_push.xml"
    rows = doc["rollout"]
    assert [(r["scene"], r["engine"], r["K"]) for r in rows] == [
        ("push[elliptic]", "mujoco", 4), ("push[elliptic]", "mujoco", 6)]
    for row in rows:
        assert "error" not in row, row.get("traceback")
        assert row["repeats"] == 2 and row["T"] == 8 and row["substeps"] == 2 and row["V"] == 4
        assert 0 < row["min_ms"] <= row["p10_ms"] <= row["median_ms"] <= row["p90_ms"]
        assert row["ms_per_physics_step"] == pytest.approx(row["median_ms"] / 16)
        assert row["build_s"] > 0 and row["first_call_s"] > 0
        assert "host_rss_delta_bytes" in row["memory"]
        assert row["settings"] == dataclasses.asdict(MujocoSettings())
        assert "check" not in row  # mujoco is the reference itself
    assert "median ms per batch" in capsys.readouterr().out


def test_a_model_file_is_a_scene_and_mjx_is_checked_on_it(tmp_path):
    """The check through the CLI on a one-variant scene from a file (started at its keyframe)."""
    model = tmp_path / "arm2.xml"
    model.write_text(ARM_XML)
    code, doc = _bench(tmp_path, "--no-push", "--model", str(model), "--engines", "mujoco,mjx",
                       "--engine-option", "mujoco.nthread=1", "--ks", "4", "--horizon", "6",
                       "--substeps", "1", "--repeats", "1")
    rows = {r["engine"]: r for r in doc["rollout"]}
    assert set(rows) == {"mujoco", "mjx"}
    for row in rows.values():
        assert "error" not in row, row.get("traceback")
        assert (row["scene"], row["K"], row["T"], row["substeps"], row["V"]) == (
            "arm2", 4, 6, 1, 1)
    assert rows["mujoco"]["settings"]["nthread"] == 1
    assert doc["reference"]["settings"]["nthread"] == 1
    check = rows["mjx"]["check"]
    assert check["passed"], check["failures"]
    assert check["distinct_final_qpos"] == check["expected_distinct"] == 2
    assert "variant_pairs_min_gap" not in check  # one variant: nothing to pair
    assert code == 0


def test_warp_on_cpu_matches_mujoco(tmp_path):
    _warp_engine_or_skip()
    code, doc = _bench(tmp_path, "--engines", "mujoco,warp", "--engine-option",
                       "warp.device=cpu", "--ks", "4", "--repeats", "1")
    rows = {r["engine"]: r for r in doc["rollout"]}
    warp = rows["warp"]
    assert "error" not in warp, warp.get("traceback")
    assert warp["settings"]["device"] == "cpu" and warp["warp"]["device"] == "cpu"
    assert warp["warp"]["cuda_graph"] is False
    check = warp["check"]
    assert check["passed"], check["failures"]
    assert check["variant_pairs_identical"] == 0 and check["second_differs_from_first"]
    assert code == 0


def test_bad_engine_option_fails_at_parse_time_with_the_valid_fields(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--engine-option", "warp.iteratons=5", "--json", str(tmp_path / "x")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "iteratons" in err and "valid fields: device, nconmax, njmax, iterations" in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--engine-option", "warp.nconmax=many"], "cannot read 'many'"),
        (["--engine-option", "warp.nconmax=0"], "nconmax must be a positive int"),
        (["--engine-option", "bullet.x=1"], "unknown engine 'bullet'"),
        (["--engine-option", "nconmax=16"], "is not ENGINE.KEY=VALUE"),
        (["--variant", "levels"], "is not NAME:ENGINE.KEY=VALUE"),
        (["--variant", "mixed:warp.iterations=5,mujoco.nthread=2"], "one variant sets one"),
        (["--ks", "4,x"], "comma-separated integers"),
        (["--ks", "0"], "every K must be an integer >= 1"),
        (["--engines", "mujoco,bullet"], "unknown engines ['bullet']"),
        (["--repeats", "0"], "must be >= 1"),
        (["--agent", "mppi_gym/Nope-v0"], "unknown task id 'mppi_gym/Nope-v0'"),
    ],
)
def test_bad_options_fail_at_parse_time(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        main(["bench", *argv, "--json", str(tmp_path / "x.json")])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_variants_add_rows_over_the_engine_options():
    from mppi_gym.bench.commands import engine_variants, variant_spec

    spec = variant_spec("allsensors:warp.skip_unrecorded_sensors=0,warp.iterations=5")
    assert spec == ("allsensors", "warp", ("skip_unrecorded_sensors=0", "iterations=5"))
    assert variant_spec("warp[16:64]:warp.nconmax=16,warp.njmax=64") == (
        "warp[16:64]", "warp", ("nconmax=16", "njmax=64"))
    assert variant_spec("gpu1:warp.device=cuda:1") == ("gpu1", "warp", ("device=cuda:1",))
    pytest.importorskip("mujoco_warp", reason="the rows below need the warp engine installed")
    rows, reference = engine_variants(
        ["mujoco", "warp"], [("warp", "device=cpu"), ("mujoco", "nthread=2")], [spec])
    assert [v.label for v in rows] == ["mujoco", "warp", "allsensors"]
    levels = rows[2].settings()
    assert levels == WarpSettings(device="cpu", skip_unrecorded_sensors=False, iterations=5)
    assert rows[1].settings() == WarpSettings(device="cpu")
    assert reference.settings() == MujocoSettings(nthread=2)
    # Over a task's own settings (the agent benchmark): the options win, the rest is kept.
    assert rows[2].settings(WarpSettings(iterations=4, nconmax=16)) == WarpSettings(
        device="cpu", skip_unrecorded_sensors=False, iterations=5, nconmax=16)
    with pytest.raises(SystemExit, match="name 'warp' is taken"):
        engine_variants(["warp"], [], [("warp", "warp", ("skip_unrecorded_sensors=0",))])
    with pytest.raises(SystemExit, match="given for warp, which no row runs"):
        engine_variants(["mujoco"], [("warp", "device=cpu")], [])
    with pytest.raises(ValueError, match="has no field 'nope'"):
        EngineVariant("x", "warp", ("nope=1",))


def test_agent_rows_time_act_next_to_the_bare_rollout(tmp_path):
    code, doc = _bench(tmp_path, "--no-push", "--engines", "mujoco", "--ks", "16",
                       "--repeats", "2", "--agent", "mppi_gym/PointNav-v0",
                       "--agent-horizon", "4")
    (row,) = doc["agent"]
    assert "error" not in row, row.get("traceback")
    assert (row["env_id"], row["engine"], row["K"], row["T"]) == (
        "mppi_gym/PointNav-v0", "mujoco", 16, 4)
    assert row["act_repeats"] == row["rollout_repeats"] == 2
    assert row["act_median_ms"] > 0 and row["rollout_median_ms"] > 0
    assert row["act_over_rollout"] == pytest.approx(row["act_median_ms"]
                                                    / row["rollout_median_ms"])
    assert code == 0


# --------------------------------------------------------------------------- the checker


class _Wrapped:
    """A mujoco engine behind a fault: what the equivalence check must catch."""

    name = "mujoco"

    def __init__(self, inner, fault, variants=None):
        self.inner, self.fault, self.first = inner, fault, None
        self.model, self.num_samples = inner.model, inner.num_samples
        self.horizon, self.substeps = inner.horizon, inner.substeps
        self.variants = variants if variants is not None else inner.variants

    def rollout(self, state, controls):
        traj = self.inner.rollout(state, controls)
        fields = {f: np.array(getattr(traj, f)) for f in ("qpos", "qvel", "sensordata")}
        if self.fault == "same_world":  # every world returns world 0's trajectory
            fields = {f: np.broadcast_to(v[:1], v.shape).copy() for f, v in fields.items()}
        if self.fault == "stale":  # every call returns the first call's outputs
            self.first = self.first or fields
            fields = self.first
        if self.fault == "drift":  # a small error that grows along the horizon
            fields["qpos"] = fields["qpos"] + 1e-2 * np.linspace(0, 1, self.horizon)[:, None]
        return Trajectory(**fields, layout=traj.layout)


@pytest.fixture(scope="module")
def push_engines():
    scene = push_scene(num_variants=4, seed=0)
    make = lambda variants: make_engine("mujoco", variants, 8, scene.horizon,  # noqa: E731
                                        scene.substeps, MujocoSettings(nthread=1))
    engines = {"reference": make(scene.variants), "other": make(scene.variants),
               "nominal_only": make(scene.variants[:1])}
    yield scene, engines
    for engine in engines.values():
        engine.close()


def test_a_correct_engine_passes(push_engines):
    scene, engines = push_engines
    result = check_engine(engines["other"], engines["reference"], scene.state, seed=5)
    assert result["passed"], result["failures"]
    assert result["first"]["qpos_max_err"] == 0.0 and result["first"]["worlds_within_tol"] == 1
    assert result["distinct_final_qpos"] == result["expected_distinct"] == 4
    assert result["variant_pairs_identical"] == 0 and result["variant_pairs_min_gap"] > 0
    assert result["second_differs_from_first"] is True


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("same_world", "worlds with distinct controls end in distinct states"),
        ("stale", "returned the first call's trajectories"),
        ("drift", "of worlds within tolerance"),
        ("nominal_only", "variants do not reach the worlds"),
    ],
)
def test_the_check_catches_a_broken_engine(push_engines, fault, message):
    scene, engines = push_engines
    if fault == "nominal_only":  # claims 4 variants, runs variant 0 in every world
        broken = _Wrapped(engines["nominal_only"], None, variants=scene.variants)
    else:
        broken = _Wrapped(engines["other"], fault)
    result = check_engine(broken, engines["reference"], scene.state, seed=5)
    assert not result["passed"]
    assert any(message in f for f in result["failures"]), result["failures"]


def test_compare_counts_the_worlds_out_of_tolerance():
    rng = np.random.default_rng(0)
    ref = {f: rng.normal(size=(10, 5, 3)) for f in ("qpos", "qvel", "sensordata")}
    assert compare(ref, ref)["worlds_within_tol"] == 1.0
    bad = {f: v.copy() for f, v in ref.items()}
    bad["qpos"][[2, 7], 4, 1] += 2 * TOLERANCE["qpos"]  # two worlds off at their last step
    bad["qvel"][3] = np.nan  # NaN is never within tolerance
    result = compare(bad, ref)
    assert result["worlds_within_tol"] == pytest.approx(0.7)
    assert result["qpos_max_err"] == pytest.approx(2 * TOLERANCE["qpos"])
    assert result["qpos_median_world_err"] == 0.0
    # sensordata's tolerance scales with the reference's magnitude, qpos's does not.
    big = {f: 100 * v for f, v in ref.items()}
    off = {f: v + 0.5 for f, v in big.items()}
    assert compare(off, big, {"sensordata": 1e-2})["worlds_within_tol"] == 1.0
    assert compare(off, big, {"qpos": 1e-2})["worlds_within_tol"] == 0.0
    with pytest.raises(ValueError, match="same K, T and model"):
        compare({"qpos": np.zeros((2, 3, 1))}, {"qpos": np.zeros((2, 4, 1))}, {"qpos": 1.0})


def test_control_generators(pusher_model):
    u = random_controls(pusher_model, 5, 3, seed=1)
    assert u.shape == (5, 3, 2) and np.all(np.abs(u) <= 1.0)
    np.testing.assert_array_equal(u, random_controls(pusher_model, 5, 3, seed=1))
    pairs = paired_controls(pusher_model, 5, 3, seed=1)
    assert pairs.shape == (5, 3, 2)
    np.testing.assert_array_equal(pairs[0], pairs[1])
    np.testing.assert_array_equal(pairs[2], pairs[3])
    assert not np.array_equal(pairs[1], pairs[2])


# --------------------------------------------------------------------------- the pieces


def test_reports_carry_provenance_and_keep_finished_rows(tmp_path):
    path = tmp_path / "sub" / "report.json"
    write_report(str(path), {"engine": "mujoco", "value": np.float32(1.5), "n": np.int64(3)},
                 "mppi-gym run x")
    doc = json.loads(path.read_text())
    assert list(doc)[:3] == ["date", "command", "machine"]
    assert (doc["command"], doc["value"], doc["n"]) == ("mppi-gym run x", 1.5, 3)
    assert set(doc["machine"]) == {"cpu", "cores", "gpu", "platform", "python", "versions"}

    report = IncrementalReport(path, {"rollout": [], "note": "x"}, "mppi-gym bench")
    assert json.loads(path.read_text())["rollout"] == []
    report.add("rollout", {"K": 4, "median_ms": np.float64(2.0)})
    # On disk after every row: a crash after this keeps it.
    assert json.loads(path.read_text())["rollout"] == [{"K": 4, "median_ms": 2.0}]
    with pytest.raises(KeyError, match="no row section 'agent'"):
        report.add("agent", {})
    assert machine_info()["cores"] >= 1


def test_timing_stats_and_memory_probe():
    stats = stats_ms([4.0, 1.0, 3.0, 2.0, 5.0])
    assert (stats["median_ms"], stats["min_ms"], stats["repeats"]) == (3.0, 1.0, 5)
    assert stats["p10_ms"] == pytest.approx(1.4) and stats["p90_ms"] == pytest.approx(4.6)
    assert set(stats_ms([1.0], prefix="act_")) == {
        "act_median_ms", "act_p10_ms", "act_p90_ms", "act_min_ms", "act_repeats"}
    row: dict = {}
    with pytest.raises(RuntimeError), memory_probe(row):
        _ = np.ones(1 << 20)
        raise RuntimeError("a failed build still records memory")
    assert "host_rss_delta_bytes" in row["memory"]


def test_scenes(tmp_path):
    scene = push_scene(num_variants=3, seed=0)
    assert scene.name == "push[elliptic]" and scene.model.opt.cone == 1  # mjCONE_ELLIPTIC
    assert (scene.horizon, scene.substeps, scene.model.opt.timestep) == (8, 2, 0.02)
    masses = {m.body("box").mass[0] for m in scene.variants}
    assert len(masses) == 3 and 0.3 in masses  # variant 0 is the nominal model
    np.testing.assert_array_equal(scene.state.qpos, scene.model.key_qpos[0])
    assert push_scene(1, cone="pyramidal").model.opt.cone == 0
    assert push_spec().option.cone == 1
    with pytest.raises(ValueError, match="cone must be one of elliptic, pyramidal"):
        push_spec("round")  # type: ignore[arg-type]
    arm = tmp_path / "arm2.xml"
    arm.write_text(ARM_XML)
    from_file = file_scene(arm, horizon=5, substeps=3)
    assert (from_file.name, from_file.horizon, from_file.substeps) == ("arm2", 5, 3)
    np.testing.assert_array_equal(from_file.state.qpos, [0.3, -0.5])  # its first keyframe
    with pytest.raises(ValueError, match="does not exist"):
        file_scene(tmp_path / "missing.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><geom type='nope'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="does not compile"):
        file_scene(broken)


def test_a_failing_engine_costs_only_its_own_row(tmp_path):
    """An engine that cannot be built leaves an error row; the others are measured, exit 1."""
    _warp_engine_or_skip()
    import warp as wp

    wp.init()
    if wp.get_cuda_device_count() > 0:
        pytest.skip("this machine has a CUDA device, so warp.device=cuda:0 would work")
    code, doc = _bench(tmp_path, "--engines", "warp,mujoco", "--engine-option",
                       "warp.device=cuda:0", "--ks", "4", "--repeats", "1")
    warp, mujoco_row = doc["rollout"]
    assert warp["engine"] == "warp" and "cuda:0" in warp["error"] and warp["traceback"]
    assert "error" not in mujoco_row and mujoco_row["median_ms"] > 0
    assert code == 1


@pytest.mark.parametrize("engine", ["mujoco", "warp"])
def test_latency_table_rows_and_markdown(tmp_path, engine):
    """bench --table: one row per task x engine x K with act, rollout and floor, and a
    LATENCY.md beside the JSON that lists it. DiffDrivePushBox's planner takes one substep
    where its world takes two: the floor runs the planner's steps."""
    if engine == "warp":
        pytest.importorskip("mujoco_warp", reason="the warp rows need the gpu extra")
    option = "mujoco.nthread=2" if engine == "mujoco" else "warp.device=cpu"
    path = tmp_path / "latency" / "cpu.json"
    path.parent.mkdir()
    argv = ["bench", "--table", "--engines", engine, "--ks", "4,8", "--agent",
            "mppi_gym/PointNav-v0", "--agent", "mppi_gym/DiffDrivePushBox-v0",
            "--table-seconds", "0.01", "--warmup", "1", "--engine-option", option,
            "--json", str(path)]
    assert main(argv) == 0
    doc = json.loads(path.read_text())
    rows = doc["latency"]
    assert [(r["env_id"].split("/")[1], r["engine"], r["K"]) for r in rows] == [
        ("PointNav-v0", engine, 4), ("PointNav-v0", engine, 8),
        ("DiffDrivePushBox-v0", engine, 4), ("DiffDrivePushBox-v0", engine, 8)]
    assert [r["substeps"] for r in rows] == [1, 1, 1, 1]
    for row in rows:
        assert row["physics_steps"] == row["T"] * row["substeps"] + 1
        for timing in ("act", "rollout", "floor"):
            assert row[timing]["n"] >= 10  # the minimum number of calls
            assert 0 < row[timing]["median_ms"] <= row[timing]["p99_ms"]
        assert row["act_over_floor"] == row["act"]["median_ms"] / row["floor"]["median_ms"]
    table = (path.parent / "LATENCY.md").read_text()
    assert table.count(f"| PointNav-v0 | {engine} |") == 2 and "[cpu.json](cpu.json)" in table
    import mujoco

    assert f"mujoco {mujoco.__version__}" in table  # the versions column


def test_mujoco_floor_rolls_out_what_the_engine_does():
    """The latency floor is fair: loaded with a plan's state and sampled controls, the raw
    rollout reproduces the engine's trajectory (the same variants, steps and contacts)."""
    import dataclasses

    import gymnasium as gym

    from mppi_gym.agents import MPPIAgent
    from mppi_gym.bench.latency import MujocoFloor
    from mppi_gym.engines import State

    env = gym.make("mppi_gym/PandaPush-v0")
    task = env.unwrapped.task
    agent = MPPIAgent(task, dataclasses.replace(task.mppi, num_samples=12, num_variants=3,
                                                     eta_min=1.0, eta_max=5.0),
                      engine="mujoco")
    obs, _ = env.reset(seed=3)
    obs, *_ = env.step(agent.act(obs))
    agent.act(obs)
    parts = task.split_obs(obs)
    state = State(np.asarray(parts.qpos), np.asarray(parts.qvel))
    controls = np.asarray(agent.last.controls)
    engine = agent.engine
    traj = engine.rollout(state, controls)
    floor = MujocoFloor(engine.variants, 12, engine.horizon, engine.substeps, 2)
    floor.load(state, controls)
    floor()
    sub = engine.substeps
    np.testing.assert_array_equal(floor.out_sensors[:, sub::sub], traj.sensordata)
    assert len({id(m) for m in floor.models}) == 3  # rollout k uses variant k mod V
    agent.close()
