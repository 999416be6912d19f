"""The optimization-fabrics baseline: kinematics, behaviour on seeded episodes, bad input.

Tests that need the planner run only where the fabrics environment exists
(``bash scripts/fabrics_env.sh``, or ``$MPPI_GYM_FABRICS_PYTHON``); they skip, saying so,
elsewhere. The Panda's kinematics test also needs example-robot-data (the ``urdf`` extra).
"""

from __future__ import annotations

import ast

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.fabrics import (
    FabricsAgent,
    FabricsUnavailable,
    fabrics_forward_kinematics,
    fabrics_python,
    problem_for,
)
from mppi_gym.agents.fabrics.client import SERVER, PlannerProcess
from mppi_gym.evaluation import run_episodes
from mppi_gym.robots.urdf_paths import find_package
from mppi_gym.tasks.panda_push import PandaPushTask
from mppi_gym.tasks.panda_reach import PandaReachTask


def _fabrics_or_skip() -> None:
    try:
        fabrics_python()
    except FabricsUnavailable as err:
        pytest.skip(f"no fabrics environment ({err})")


@pytest.fixture(scope="module")
def point_world():
    _fabrics_or_skip()
    env = gym.make("mppi_gym/PointNav-v0")
    agent = FabricsAgent(env.unwrapped.task)
    yield env, agent
    agent.close()
    env.close()


def test_the_server_imports_nothing_of_the_package():
    # It runs in the fabrics environment, where mppi_gym (and numpy 2, jax) are absent.
    tree = ast.parse(SERVER.read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not any(name.split(".")[0] == "mppi_gym" for name in names), names


def test_a_missing_environment_says_how_to_make_one(tmp_path):
    with pytest.raises(FabricsUnavailable, match=r"scripts/fabrics_env\.sh"):
        fabrics_python(tmp_path / "no-python")


def test_only_the_motion_planning_tasks_and_known_settings_are_accepted():
    with pytest.raises(NotImplementedError, match=r"no fabrics problem for task PandaPushTask: "
                                                  r"implement PandaPushTask\.fabrics_problem"):
        problem_for(PandaPushTask())
    with pytest.raises(ValueError, match=r"unknown fabrics planner settings.*damper_beta"):
        problem_for(PandaReachTask(), {"damper_betta": "1.0"})


def test_the_agent_reaches_the_goal_without_contact_on_seeded_episodes(point_world):
    env, agent = point_world
    # Seeds the committed 100-episode run solved (benchmarks/fabrics/point_nav.json).
    results = run_episodes(env, agent, episodes=1, seed=1)
    results += run_episodes(env, agent, episodes=1, seed=22)
    for r in results:
        assert r.is_success, (r.seed, r.metrics)
        assert r.metrics["contact_count"] == 0
        assert r.metrics["goal_distance"] < 0.1
    # The same seed again gives the same episode: the planner keeps nothing between them.
    again = run_episodes(env, agent, episodes=1, seed=1)[0]
    assert again.steps == results[0].steps
    assert again.metrics["path_length"] == pytest.approx(results[0].metrics["path_length"])


def test_the_command_is_the_acceleration_integrated_over_one_step(point_world):
    env, agent = point_world
    obs, _ = env.reset(seed=3)
    for _ in range(5):  # from rest, then moving
        action = agent.act(obs)
        parts = agent.task.split_obs(obs)
        expected = np.clip(parts.qvel + agent.dt * agent.last.qddot, -1.5, 1.5)
        np.testing.assert_allclose(action, expected)
        assert agent.last.solve_s > 0 and agent.last.roundtrip_s >= agent.last.solve_s
        obs, *_ = env.step(action)
    assert np.abs(agent.last.qddot[:2]).max() > 0  # the attractor pulls


def test_a_wrong_observation_is_refused(point_world):
    env, agent = point_world
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(22,\), expected \(23,\)"):
        agent.act(obs[:-1])
    bad = obs.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match=r"non-finite entries at \[7\]"):
        agent.act(bad)


def test_the_server_answers_a_bad_request_with_an_error_and_keeps_serving(point_world):
    _fabrics_or_skip()
    process = PlannerProcess()
    try:
        with pytest.raises(RuntimeError, match="unknown op 'plan'"):
            process.request({"op": "plan"})
        with pytest.raises(RuntimeError, match="send a build request first"):
            process.request({"op": "act", "q": [0, 0, 0], "qdot": [0, 0, 0], "goal": [1, 0],
                             "obstacles": []})
    finally:
        process.close()


def test_fabrics_kinematics_match_the_mujoco_panda():
    """fabrics' FK from example-robot-data's URDF against the task's MJCF Panda
    (mppi_gym/robots/panda.py): link1..link7 origins and the flange (the task's ee site,
    URDF panda_link8) at random joint configurations within the joint ranges."""
    _fabrics_or_skip()
    try:
        find_package("example-robot-data")
    except FileNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install -e '.[urdf]')")
    task = PandaReachTask()
    model = task.spec().compile()
    data = mujoco.MjData(model)
    low, high = model.jnt_range[:7].T
    rng = np.random.default_rng(7)
    qs = rng.uniform(low, high, (20, 7))
    fab = fabrics_forward_kinematics(task, qs)
    assert problem_for(task).links == tuple(f"panda_link{i}" for i in range(1, 9))
    for q, positions in zip(qs, fab, strict=True):
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        mj = [data.body(f"panda/link{i}").xpos for i in range(1, 8)]
        mj.append(data.site("panda/ee").xpos)
        np.testing.assert_allclose(positions, np.array(mj), atol=1e-9)


def test_the_agent_answers_with_the_same_kinematics(point_world):
    _env, agent = point_world
    q = np.array([1.0, -2.0, 0.7])
    np.testing.assert_allclose(agent.forward_kinematics(q), [[1.0, -2.0, 0.0]], atol=1e-12)
