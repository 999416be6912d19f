"""The real-time loop: plans played by time, the newest observation planned on, the brake when
the planner stalls or its plan runs out, errors and stops from the planner thread, the figures
and `mppi-gym run --realtime`. Fake planners make the behaviour exact; counts are asserted,
never durations."""

from __future__ import annotations

import dataclasses
import itertools
import json
import threading
import time

import gymnasium as gym
import numpy as np
import pytest

import mppi_gym
from mppi_gym.agents import MPPIAgent
from mppi_gym.cli import main
from mppi_gym.realtime import (
    AgentPlanner,
    Plan,
    RealtimeLoop,
    RealtimeSettings,
    summarize_realtime,
)
from mppi_gym.realtime.commands import budget_hint, realtime_table
from mppi_gym.realtime.planners import (
    REALTIME_BUDGET_FRACTION,
    PlanFollower,
    realtime_rollout_budget,
)
from mppi_gym.settings import MujocoSettings

ID = "mppi_gym/PointNav-v0"
NU = 3


def world(steps: int) -> gym.Env:
    return gym.make(ID, max_episode_steps=steps)


class FakePlanner:
    """Plans whose row i is ``[seq, i, step-of-the-observation]``; call ``n`` of an episode
    (0-based) blocks on ``release`` when ``n`` is in ``stall_at`` and raises when it is
    ``fail_at``."""

    def __init__(self, horizon: int = 50, stall_at: tuple[int, ...] = (), fail_at: int = -1,
                 delay_s: float = 0.0) -> None:
        self.brake = np.full(NU, -7.0)
        self.dt = 0.04
        self.horizon, self.stall_at, self.fail_at, self.delay_s = (horizon, stall_at, fail_at,
                                                                   delay_s)
        self.release = threading.Event()
        self.calls = 0
        self.seen: list[np.ndarray] = []

    def plan(self, obs: np.ndarray) -> Plan:
        n = self.calls
        self.calls += 1
        self.seen.append(obs)
        if n == self.fail_at:
            raise RuntimeError("the planner broke")
        if n in self.stall_at:
            self.release.wait(10.0)
        if self.delay_s:
            time.sleep(self.delay_s)
        rows = np.stack([np.array([n, i, 0.0]) for i in range(self.horizon)])
        return Plan(rows, {"plan_time_s": 0.0})

    def reset(self) -> None:
        self.calls = 0


def run_one(planner, steps, settings, release_at=None):
    """One episode of ``steps`` steps; the planner is released at step ``release_at`` (default:
    the last), so that its thread can end. Returns (record, plan events, step events)."""
    plans, moves = [], []
    release_at = steps - 1 if release_at is None else release_at

    def on_step(event):
        moves.append(event)
        if event.step >= release_at and hasattr(planner, "release"):
            planner.release.set()

    env = world(steps)
    loop = RealtimeLoop(env, planner, settings, on_plan=plans.append, on_step=on_step)
    try:
        loop.warm_up()
        record = loop.run_episode(seed=0)
    finally:
        env.close()
    return record, plans, moves


def test_plan_follower_plays_rows_by_time_and_brakes_on_timeout_or_end():
    brake = np.zeros(2)
    f = PlanFollower(brake, dt=0.1, timeout_s=0.5)
    assert f.command(0.0).why == "no plan"
    plan = np.arange(6.0).reshape(3, 2)
    f.update(plan, obs_time=10.0, received=10.05, seq=4)
    for t, row in ((10.0, 0), (10.1, 1), (10.19, 2), (10.2, 2)):
        cmd = f.command(t)
        assert (cmd.source, cmd.index, cmd.seq) == ("plan", row, 4)
        np.testing.assert_array_equal(cmd.action, plan[row])
    assert f.command(10.3).why == "exhausted"
    late = f.command(10.1, now=10.05 + 0.51)
    assert (late.source, late.why) == ("brake", "timeout") and np.all(late.action == brake)
    with pytest.raises(ValueError, match=r"\(T, 2\)"):
        f.update(np.zeros((3, 4)), 0.0, 0.0, 0)
    with pytest.raises(ValueError, match="positive"):
        PlanFollower(brake, dt=0.0, timeout_s=1.0)


def test_each_step_plays_the_row_of_its_time_in_the_newest_plan():
    planner = FakePlanner()
    record, plans, moves = run_one(planner, 30, RealtimeSettings(rate_hz=25, timeout_s=5.0))
    assert record.steps == len(moves) == 30 and record.brakes.total() == 0
    step_of = {e.seq: e.step for e in plans}
    assert plans[0].step == 0 and plans[0].seq == 0
    for m in moves:
        assert m.source == "plan"
        # the row of this step's time: steps since the plan's observation
        assert m.index == m.step - step_of[m.plan_seq]
        np.testing.assert_array_equal(m.action, [m.plan_seq, m.index, 0.0])
        assert step_of[m.plan_seq] <= m.step
    # plans replace each other in order: a step never goes back to an older plan
    seqs = [m.plan_seq for m in moves]
    assert seqs == sorted(seqs) and seqs[-1] > 0
    # every plan is made from an observation newer than the one before
    assert all(b.step > a.step for a, b in itertools.pairwise(plans))
    # the observation planned on is the world's (the planner got what the world published)
    np.testing.assert_array_equal(planner.seen[0], plans[0].obs)


def test_a_stalled_planner_makes_the_world_brake():
    planner = FakePlanner(stall_at=(1,))  # the second plan never comes until the end
    record, _, moves = run_one(planner, 25, RealtimeSettings(rate_hz=25, timeout_s=0.12))
    assert {m.plan_seq for m in moves if m.source == "plan"} == {0}  # only the first
    sources = [m.source for m in moves]
    assert sources[0] == "plan" and "brake" in sources
    first_brake = sources.index("brake")
    # once braking, it brakes to the end (no plan comes), with the planner's brake action
    assert all(m.source == "brake" and m.why == "timeout" for m in moves[first_brake:])
    assert all(np.array_equal(m.action, planner.brake) for m in moves[first_brake:])
    assert record.brakes["timeout"] == len(moves) - first_brake
    assert summarize_realtime([record])["world"]["brake_steps"] == record.brakes["timeout"]


def test_a_plan_that_runs_out_gives_the_brake():
    planner = FakePlanner(horizon=3, stall_at=(1,))
    record, _, moves = run_one(planner, 8, RealtimeSettings(rate_hz=25, timeout_s=30.0))
    assert [m.index for m in moves[:3]] == [0, 1, 2]
    assert [m.why for m in moves[3:]] == ["exhausted"] * 5
    assert record.brakes == {"exhausted": 5}


def test_a_slow_planner_misses_deadlines_and_plans_on_the_newest_observation():
    planner = FakePlanner(delay_s=0.1)  # 2.5 world steps per plan at 25 Hz
    record, plans, _ = run_one(planner, 30, RealtimeSettings(rate_hz=25, timeout_s=5.0))
    gaps = [b.step - a.step for a, b in itertools.pairwise(plans[1:])]
    assert gaps and max(gaps) > 1  # observations in between were never planned on
    assert record.late_plans > 0 and record.missed == record.late_plans + record.skipped_ticks
    assert all(e.late for e in plans[1:])
    summary = summarize_realtime([record])
    assert summary["planner"]["missed_fraction"] > 0.5
    assert summary["planner"]["plans"] == record.plans == len(plans) - 1


def test_a_planner_error_is_raised_by_the_world_and_stop_ends_the_run():
    env = world(50)
    loop = RealtimeLoop(env, FakePlanner(fail_at=2), RealtimeSettings(rate_hz=25))
    with pytest.raises(RuntimeError, match="the planner broke"):
        loop.run_episode(seed=0)
    loop = RealtimeLoop(env, FakePlanner(), RealtimeSettings(rate_hz=25))
    loop.on_step.append(lambda e: loop.stop() if e.step == 3 else None)
    records = loop.run(episodes=5)
    assert len(records) == 1 and records[0].steps == 4
    env.close()


def test_settings_and_arguments_are_checked():
    with pytest.raises(ValueError, match="rate_hz"):
        RealtimeSettings(rate_hz=0.0)
    with pytest.raises(ValueError, match="timeout_s"):
        RealtimeSettings(timeout_s=float("nan"))
    with pytest.raises(TypeError, match="valid fields"):
        RealtimeSettings(rate=25)  # type: ignore[call-arg]
    assert RealtimeSettings().rate(0.04) == 25 and RealtimeSettings().timeout(0.04) == 0.2
    env = world(5)
    planner = FakePlanner()
    planner.brake = np.zeros(2)
    with pytest.raises(ValueError, match="brake action has shape"):
        RealtimeLoop(env, planner)
    loop = RealtimeLoop(env, FakePlanner())
    with pytest.raises(ValueError, match="one of them"):
        loop.run()
    with pytest.raises(ValueError, match="duration_s"):
        loop.run(duration_s=-1.0)
    env.close()


@pytest.fixture(scope="module")
def small_agent():
    task = mppi_gym.make_task(ID)
    agent = MPPIAgent(task, dataclasses.replace(task.mppi, num_samples=16, horizon=6),
                      engine="mujoco")
    yield agent
    agent.close()


def test_the_agent_exposes_its_plan(small_agent):
    env = world(5)
    obs, _ = env.reset(seed=1)
    small_agent.reset()
    action = small_agent.act(obs)
    plan = small_agent.last.plan
    assert plan.shape == (6, NU)
    np.testing.assert_allclose(plan[0], action, rtol=1e-6)
    task = small_agent.task
    assert np.all(plan >= task.ctrl_low) and np.all(plan <= task.ctrl_high)
    np.testing.assert_array_equal(task.brake_action(), np.zeros(NU))
    env.close()


def test_mppi_in_real_time(small_agent):
    plans = []
    env = world(20)
    loop = RealtimeLoop(env, AgentPlanner(small_agent), RealtimeSettings(rate_hz=25),
                        on_plan=plans.append)
    (record,) = loop.run(episodes=1, seed=3)
    env.close()
    assert record.steps == 20 and record.plans >= 1 and len(record.latency_s) >= 1
    # the viewer's hook: each event holds the agent's diagnostics and the plan it played
    assert plans[0].plan.raw is not None and plans[0].plan.actions.shape == (6, NU)
    np.testing.assert_array_equal(plans[-1].plan.actions, plans[-1].plan.raw.plan)
    row = record.summary()
    assert row["steps"] == 20 and "is_success" in row and row["latency_ms"]["count"] >= 1


def test_a_budgeted_planner_reports_the_samples_it_rolled_out(capsys):
    task = mppi_gym.make_task(ID)
    # A budget no second slice fits: one thread rolls out 4 of 16 samples a plan.
    agent = MPPIAgent(task, dataclasses.replace(task.mppi, num_samples=16, horizon=6),
                      engine="mujoco",
                      settings=MujocoSettings(budget_ms=1e-6, chunks=4, nthread=1))
    env = world(12)
    (record,) = RealtimeLoop(env, AgentPlanner(agent), RealtimeSettings(rate_hz=25)).run(
        episodes=1, seed=3)
    env.close()
    agent.close()
    summary = summarize_realtime([record])
    assert summary["samples"] == {"num_samples": 16, "median": 4.0, "min": 4,
                                  "short_fraction": 1.0}
    assert "samples rolled out  median 4 of 16" in realtime_table(summary)
    # Without the counts (e.g. an older server over the bridge) there is no such row.
    record.diagnostics = [{"plan_time_s": 0.01}]
    assert summarize_realtime([record])["samples"] == {}


def test_a_run_that_misses_deadlines_is_told_of_the_rollout_budget(small_agent):
    summary = {"planner": {"missed_fraction": 0.05, "rate_hz": 25.0}}
    assert "--engine-option budget_ms=20 " in budget_hint(summary, small_agent)
    assert budget_hint({"planner": {"missed_fraction": 0.005, "rate_hz": 25.0}},
                       small_agent) is None
    budgeted = MPPIAgent(small_agent.task, small_agent.config, engine="mujoco",
                         settings=MujocoSettings(budget_ms=30.0))
    assert budget_hint(summary, budgeted) is None  # it has one already
    budgeted.close()


def test_run_realtime_cli(tmp_path, capsys):
    path = tmp_path / "rt.json"
    code = main(["run", ID, "--engine", "mujoco", "--samples", "16", "--horizon", "4",
                 "--realtime", "--rate", "25", "--episodes", "2", "--env-kwarg",
                 "max_episode_steps=10", "--json", str(path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "deadline misses" in out and "obs->action" in out
    report = json.loads(path.read_text())
    assert report["complete"] is True and report["realtime"]["rate_hz"] == 25
    assert report["command"].startswith("mppi-gym run") and report["machine"]["cores"] >= 1
    assert len(report["episodes"]) == 2 and report["summary"]["world"]["steps"] == 20
    assert {"missed_fraction", "achieved_rate_hz"} <= set(report["summary"]["planner"])
    # Real time plans within a rollout budget that follows the rate unless told otherwise,
    # and says how many samples it rolled out.
    assert report["engine_settings"]["budget_ms"] == pytest.approx(
        REALTIME_BUDGET_FRACTION * 1e3 / 25)
    assert "samples rolled out" in out
    assert report["summary"]["samples"]["num_samples"] == 16
    assert main(["run", ID, "--engine", "mujoco", "--samples", "16", "--horizon", "4",
                 "--realtime", "--episodes", "1", "--env-kwarg", "max_episode_steps=3",
                 "--engine-option", "budget_ms=None", "--json", str(path)]) == 0
    assert json.loads(path.read_text())["engine_settings"]["budget_ms"] is None
    assert main(["run", ID, "--rate", "25"]) == 2
    assert "only apply with --realtime" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", ID, "--realtime", "--rate", "0"])


def test_real_time_gives_the_rollout_a_budget_where_the_engine_can_keep_one():
    settings, line = realtime_rollout_budget("mujoco", MujocoSettings(nthread=1), 25.0)
    assert settings == MujocoSettings(nthread=1, budget_ms=REALTIME_BUDGET_FRACTION * 40.0)
    assert "rollout budget" in line and "25 Hz" in line
    kept, line = realtime_rollout_budget("mujoco", MujocoSettings(budget_ms=7.0), 25.0)
    assert kept.budget_ms == 7.0 and "as given" in line
    from mppi_gym.settings import MjxSettings

    unbounded = MjxSettings()
    same, line = realtime_rollout_budget("mjx", unbounded, 25.0)
    assert same is unbounded and "cannot bound" in line
    with pytest.raises(ValueError, match="rate_hz"):
        realtime_rollout_budget("mujoco", MujocoSettings(), 0.0)
