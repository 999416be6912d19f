"""The one world-and-planner builder (mppi_gym.envs.builder) that every command plans through."""

from __future__ import annotations

import pytest

from mppi_gym.agents import MPPIAgent
from mppi_gym.envs.builder import BuildError, build_planner, build_world_and_planner
from mppi_gym.envs.registry import make_task

ID = "mppi_gym/PointNav-v0"


def test_options_land_in_the_planner_over_the_worlds_task():
    env, agent = build_world_and_planner(
        ID, env_kwargs={"goal_distance": 2.0}, seed=3, planner="cem",
        planner_settings=["elite_fraction=0.25"], engine="mujoco",
        engine_options=["nthread=1"], num_samples=16, horizon=4,
        task_planner_options=["substeps=1"])
    try:
        assert agent.task is env.unwrapped.task and agent.task.goal_distance == 2.0
        assert (agent.config.num_samples, agent.config.horizon, agent.config.seed) == (16, 4, 3)
        assert agent.planner_settings.elite_fraction == 0.25
        assert agent.engine.settings.nthread == 1 and agent.task.planner.substeps == 1
    finally:
        agent.close()
        env.close()


def test_the_task_defaults_where_nothing_is_given():
    task = make_task(ID)
    agent = build_planner(task, engine="mujoco")
    try:
        assert isinstance(agent, MPPIAgent) and agent.config == task.mppi
        assert agent.engine.settings == task.planner.engine("mujoco")
    finally:
        agent.close()


@pytest.mark.parametrize("kwargs, message", [
    ({"env_kwargs": {"nope": 1}}, r"^mppi_gym/PointNav-v0: .*nope"),
    ({"task_planner_options": ["substep=1"]}, r"^--planner-option: PlannerSettings has no field"),
    ({"engine_options": ["nthreads=1"]}, r"nthreads"),
    ({"planner": "cem", "planner_settings": ["elite=1"]}, r"elite"),
])
def test_a_bad_option_is_one_build_error_naming_it(kwargs, message):
    with pytest.raises(BuildError, match=message):
        build_world_and_planner(ID, engine="mujoco", **kwargs)
