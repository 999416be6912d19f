"""Brax PPO on the MJX copy: the Brax env is the Gymnasium world, the policy is an agent.

PointNav is small enough for MJX on a CPU (a few ms per batched step), so the env equivalence
and a short training run (which only has to run and give a usable agent, not to learn) fit here.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("brax")

import jax
import jax.numpy as jnp

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.brax_ppo import PPOConfig, TaskBraxEnv, to_ctrl, train_ppo
from mppi_gym.evaluation import run_episodes

ENV_ID = "mppi_gym/PointNav-v0"
LAYOUT_SEED = 7


@pytest.fixture(scope="module")
def brax_env() -> TaskBraxEnv:
    return TaskBraxEnv(ENV_ID, layouts=3, layout_seed=LAYOUT_SEED)


def _reset_to(env: TaskBraxEnv, layout: int):
    reset = jax.jit(env.reset)
    for s in range(200):
        state = reset(jax.random.PRNGKey(s))
        if int(state.info["layout"]) == layout:
            return state
    raise AssertionError(f"no key in 200 drew layout {layout}")


def test_brax_env_follows_the_gymnasium_world(brax_env):
    """Same start, same actions: same observations and reward = -cost, step after step, until
    the robot first touches an obstacle (MJX's float32 contacts then part from MuJoCo C's)."""
    layout = 2
    state = _reset_to(brax_env, layout)
    world = gym.make(ENV_ID).unwrapped
    obs, _ = world.reset(seed=LAYOUT_SEED + layout)
    np.testing.assert_allclose(np.asarray(state.obs), obs, atol=1e-6)
    step = jax.jit(brax_env.step)
    rng = np.random.default_rng(0)
    rewards = []
    for _ in range(60):
        action = rng.uniform(-1, 1, brax_env.action_size).astype(np.float32)
        ctrl = np.asarray(to_ctrl(jnp.asarray(action), brax_env.action_low, brax_env.action_high))
        state = step(state, jnp.asarray(action))
        obs, reward, _, _, info = world.step(ctrl.astype(np.float64))
        if info["contact_count"] > 0:
            break
        rewards.append(reward)
        np.testing.assert_allclose(np.asarray(state.obs), obs, atol=1e-4)
        np.testing.assert_allclose(float(state.reward), reward, rtol=1e-4, atol=1e-4)
    assert len(rewards) >= 20, "the comparison needs steps before the first contact"
    assert np.ptp(rewards) > 0.1, "the robot should move, and its cost change"
    world.close()


def test_each_layout_puts_its_obstacles_into_the_model(brax_env):
    world = gym.make(ENV_ID).unwrapped
    for layout in range(3):
        world.reset(seed=LAYOUT_SEED + layout)
        model = brax_env.model_for(jnp.asarray(layout))
        for field in brax_env.scene_fields:
            np.testing.assert_allclose(np.asarray(getattr(model, field)),
                                       getattr(world.model, field), atol=1e-6, err_msg=field)
    first, second = (np.asarray(brax_env.model_for(jnp.asarray(j)).geom_pos) for j in (0, 1))
    assert np.abs(first - second).max() > 1e-3, "two layouts should place obstacles apart"
    world.close()


def test_short_training_gives_an_agent_for_the_eval_loop(brax_env):
    config = PPOConfig(num_timesteps=2048, num_envs=8, batch_size=8, num_minibatches=2,
                       unroll_length=8, num_evals=1, policy_hidden_layer_sizes=(16,),
                       value_hidden_layer_sizes=(16,))
    had_replicated = hasattr(jax, "device_put_replicated")  # JAX >= 0.10 removed it
    policy, metrics = train_ppo(brax_env, config, seed=0)
    assert "training/sps" in metrics
    assert hasattr(jax, "device_put_replicated") == had_replicated, "the shim must not outlive it"
    (result,) = run_episodes(ENV_ID, policy, 1, seed=0)
    assert result.summary()["steps"] > 0
    world = gym.make(ENV_ID)
    obs, _ = world.reset(seed=0)
    action = policy.act(obs)
    assert action.shape == world.action_space.shape
    assert np.all(action >= world.action_space.low) and np.all(action <= world.action_space.high)
    with pytest.raises(ValueError, match="trained on"):
        policy.act(obs[:-1])
    with pytest.raises(ValueError, match="NaN"):
        policy.act(np.full_like(obs, np.nan))
    world.close()


def test_bad_configs_are_named():
    with pytest.raises(ValueError, match="num_envs must be a positive int, got 0"):
        PPOConfig(num_envs=0)
    with pytest.raises(ValueError, match="multiple of num_envs"):
        PPOConfig(num_envs=96, batch_size=10, num_minibatches=1)
    with pytest.raises(ValueError, match="layouts must be a positive int"):
        TaskBraxEnv(ENV_ID, layouts=0)
