"""Divergence is a failure, not a cost: rollouts that blow up get weight zero on every engine,
an all-diverged plan brakes and warns, and the world reports its own instability."""

from __future__ import annotations

import dataclasses
import importlib.util
import warnings

import gymnasium as gym
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mppi_gym.agents import MPPIAgent, MPPIConfig
from mppi_gym.engines import State
from mppi_gym.engines.mujoco import MujocoEngine
from mppi_gym.planners.formulas import rollout_diverged
from mppi_gym.settings import MujocoSettings, WarpSettings
from mppi_gym.tasks import Task

# A slider whose motor is so strong that any control above ~1e-2 accelerates it past MuJoCo's
# bound (1e10) within a step: zero controls stay calm, almost every noisy sample diverges.
XML = """
<mujoco>
  <option timestep="0.01"/>
  <worldbody>
    <body name="cart">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.1 0.1 0.1" mass="1"/>
    </body>
  </worldbody>
  <actuator><motor joint="slide" gear="1e12" ctrlrange="-1 1" ctrllimited="true"/></actuator>
  <sensor><jointpos name="x" joint="slide"/></sensor>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class Weights:
    goal: float = 1.0


class BlowUp(Task):
    goal_dim = 1
    Weights = Weights
    default_mppi = MPPIConfig(num_samples=16, horizon=4, sigma=0.5, num_variants=1,
                              eta_min=2.0, eta_max=5.0)

    def spec(self) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_string(XML)

    def cost_terms(self, traj, controls, goal):
        return {"goal": self.weights.goal * jnp.abs(traj.sensor("x")[..., 0] - goal[0])}


ENGINES = [("mujoco", MujocoSettings(nthread=1)), ("mjx", None)]
if importlib.util.find_spec("mujoco_warp") is not None:
    ENGINES.append(("warp", WarpSettings(device="cpu")))
IDS = [name for name, _ in ENGINES]


def obs(task: Task, qvel: float = 0.0) -> np.ndarray:
    return task.make_obs(np.zeros(1), np.array([qvel]), np.array([0.5]), np.zeros(0))


def test_rollout_diverged_flags_nan_huge_and_engine_flags():
    qpos = np.zeros((4, 3, 2))
    qvel = np.zeros((4, 3, 2))
    qpos[1, 2, 0] = np.nan
    qvel[2, 0, 1] = 2e10
    flagged = np.array([False, False, False, True])
    np.testing.assert_array_equal(rollout_diverged(qpos, qvel, 1e10), [False, True, True, False])
    np.testing.assert_array_equal(rollout_diverged(qpos, qvel, 1e10, flagged),
                                  [False, True, True, True])
    # The bound is the config's: a tighter one catches the moderate state too.
    qvel[0, 1, 0] = 50.0
    assert bool(rollout_diverged(qpos, qvel, 10.0)[0])


def test_the_mujoco_engine_flags_the_rollouts_mujoco_reset():
    model = mujoco.MjModel.from_xml_string(XML)
    engine = MujocoEngine([model], num_samples=4, horizon=5, settings=MujocoSettings(nthread=1))
    controls = np.zeros((4, 5, 1))
    controls[1:3, 2] = 1.0  # two rollouts blow up at their third step; MuJoCo resets them
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = engine.rollout(State(np.zeros(1), np.zeros(1)), controls)
    np.testing.assert_array_equal(traj.diverged, [False, True, True, False])
    # After the reset the state looks calm: the flag is the only trace.
    assert np.all(np.isfinite(traj.qvel)) and np.abs(traj.qvel[1, -1]).max() < 1e10
    traj = engine.rollout(State(np.zeros(1), np.array([1e30])), np.zeros((4, 5, 1)))
    assert traj.diverged.all()


@pytest.mark.parametrize(("engine", "settings"), ENGINES, ids=IDS)
def test_diverged_rollouts_get_zero_weight(engine, settings):
    agent = MPPIAgent(BlowUp(), engine=engine, settings=settings)
    try:
        action = agent.act(obs(agent.task))
        d = agent.last
        costs, weights = np.asarray(d.costs), np.asarray(d.weights)
        k = agent.config.num_samples
        # The mean and brake samples are all zero controls: they cannot diverge.
        assert 1 <= d.num_diverged <= k - 2, d.num_diverged
        assert d.num_finite == k - d.num_diverged
        assert np.all(weights[~np.isfinite(costs)] == 0.0)
        assert weights.sum() == pytest.approx(1.0, rel=1e-5)
        assert np.all(np.isfinite(action)) and np.abs(action).max() <= 1.0
    finally:
        agent.close()


@pytest.mark.parametrize(("engine", "settings"), ENGINES, ids=IDS)
def test_an_all_diverged_plan_brakes_and_warns(engine, settings):
    agent = MPPIAgent(BlowUp(), engine=engine, settings=settings)
    try:
        with pytest.warns(RuntimeWarning, match="every MPPI rollout diverged"):
            action = agent.act(obs(agent.task, qvel=1e30))
        assert agent.last.num_diverged == agent.config.num_samples
        np.testing.assert_array_equal(action, np.zeros(1))
        # A calm state afterwards plans again from scratch.
        agent.act(obs(agent.task))
        assert agent.last.num_finite > 0
    finally:
        agent.close()


def test_the_world_reports_its_own_instability(tmp_path, monkeypatch, capfd):
    # ... in info, without MuJoCo C printing it or writing MUJOCO_LOG.TXT into the user's folder.
    monkeypatch.chdir(tmp_path)
    env = gym.make("mppi_gym/PointNav-v0")
    try:
        env.reset(seed=0)
        action = np.zeros(env.action_space.shape)
        _, _, _, truncated, info = env.step(action)
        assert info["unstable"] is False and not truncated and "mujoco_warnings" not in info
        env.unwrapped.data.qvel[0] = 1e30
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, _, _, truncated, info = env.step(action)
        assert info["unstable"] is True and truncated and info["mujoco_warnings"] >= 1
    finally:
        env.close()
    assert "WARNING" not in capfd.readouterr().out
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_state_bound_is_checked():
    with pytest.raises(ValueError, match="state_bound must be finite and > 0, got -1"):
        MPPIConfig(state_bound=-1.0)


@pytest.mark.parametrize("nthread", [1, 2], ids=["one thread", "rollout's threads"])
def test_mujocos_warnings_are_counted_and_shown_once(nthread, tmp_path, monkeypatch, capfd):
    # One observation with a huge qvel warns in every one of the K rollouts (rollout resets
    # its MjData for each): counted into the plan, one Python warning per agent, nothing on
    # the console from MuJoCo C and no MUJOCO_LOG.TXT in the working directory.
    monkeypatch.chdir(tmp_path)
    agent = MPPIAgent(BlowUp(), engine="mujoco", settings=MujocoSettings(nthread=nthread))
    k = agent.config.num_samples
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")  # so that a second warning would be seen
            for _ in range(3):
                agent.act(obs(agent.task, qvel=1e30))
                assert agent.last.num_warnings == k
        shown = [str(w.message) for w in caught if "MuJoCo warned" in str(w.message)]
        assert len(shown) == 1 and f"MuJoCo warned {k} times" in shown[0]
        assert "QVEL" in shown[0]
        # Calm controls from a calm state: the next rollout has nothing to count.
        agent.engine.rollout(State(np.zeros(1), np.zeros(1)), np.zeros((k, 4, 1)))
        assert agent.engine.last_warnings == ()
    finally:
        agent.close()
    out, err = capfd.readouterr()
    assert "Nan, Inf or huge value" not in out + err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mujoco.get_mju_user_warning() is None  # put back as it was


def test_a_warning_handler_set_by_the_user_still_gets_mujocos_warnings():
    seen: list[str] = []
    mujoco.set_mju_user_warning(seen.append)
    try:
        engine = MujocoEngine([mujoco.MjModel.from_xml_string(XML)], 4, 5, 1,
                              MujocoSettings(nthread=1))
        engine.rollout(State(np.zeros(1), np.array([1e30])), np.zeros((4, 5, 1)))
        assert len(engine.last_warnings) == 4 and seen == list(engine.last_warnings)
        assert mujoco.get_mju_user_warning() == seen.append
    finally:
        mujoco.set_mju_user_warning(None)
