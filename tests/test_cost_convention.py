"""The cost of control step t reads the state x_{t+1} that control v_t produced (DESIGN.md).

In every engine and in the world: a one-step plan must see what its control does, and the
world's reward for a step is minus the cost the planner computes for the same control from the
same state.
"""

from __future__ import annotations

import gymnasium as gym
import jax.numpy as jnp
import numpy as np
import pytest

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.engines import State, make_engine
from mppi_gym.envs.registry import make_agent


def test_a_one_step_plan_sees_its_control_and_reaches_the_goal():
    """With horizon 1 every sample's cost depends on its own control: the costs differ, the
    weights are not uniform, and the greedy plan still drives PointNav to its goal."""
    env = gym.make("mppi_gym/PointNav-v0")
    agent = make_agent(env, engine="mujoco", horizon=1)
    k = agent.config.num_samples
    obs, _ = env.reset(seed=11)
    agent.reset()
    info: dict = {}
    for _ in range(env.spec.max_episode_steps):
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
        costs = np.asarray(agent.last.costs)
        assert np.ptp(costs[np.isfinite(costs)]) > 0.0
        assert agent.last.ess < k
        if terminated or truncated:
            break
    assert info["is_success"], info
    agent.close()
    env.close()


@pytest.mark.parametrize("env_id", ["mppi_gym/PointNav-v0", "mppi_gym/PandaPush-v0",
                                    "mppi_gym/OmniPushBox-v0"])
def test_the_world_rewards_what_the_planner_costs(env_id):
    """The world's cost terms of one step equal the planner's for the same control from the
    same state, on the world's own model (a one-step rollout holds its control while the
    sensors read x_1, as the world does). OmniPushBox's collision term reads contact forces,
    which depend on the control held, not only on the state."""
    env = gym.make(env_id, randomize_world=False)
    world = env.unwrapped
    task = world.task
    obs, _ = env.reset(seed=5)
    parts = task.split_obs(obs)
    engine = make_engine("mujoco", [world.model], 8, 1, task.substeps)
    rng = np.random.default_rng(0)
    controls = rng.uniform(task.ctrl_low, task.ctrl_high, (8, 1, task.nu))
    traj = engine.rollout(State(parts.qpos, parts.qvel), controls)
    planned = {name: np.asarray(v) for name, v in
               task.cost_terms(traj, jnp.asarray(controls), jnp.asarray(parts.goal)).items()}
    for k in (0, 5):
        env.reset(seed=5)
        _, reward, _, _, info = env.step(controls[k, 0])
        for name, value in planned.items():
            # float32 costs (JAX's default), jitted in the world and not here.
            assert info[f"cost_{name}"] == pytest.approx(float(value[k, 0]), rel=1e-5,
                                                         abs=1e-6), name
        assert reward == pytest.approx(-sum(float(v[k, 0]) for v in planned.values()),
                                       rel=1e-5, abs=1e-6)
    # The samples' controls differ and so do their costs: the check is not of a constant.
    total = sum(planned.values())
    assert np.ptp(total[:, 0]) > 0.0
    engine.close()
    env.close()
