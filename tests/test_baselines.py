"""RL baselines run through the same loop and interface as MPPI."""

from __future__ import annotations

import types

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from mppi_gym.agents.baselines import SB3Policy, algorithm
from mppi_gym.evaluation import run_episode


@pytest.fixture(scope="module")
def ppo_policy(tmp_path_factory):
    env = gym.make("mppi_gym/PointNav-v0")
    model = algorithm("PPO")("MlpPolicy", env, seed=0, device="cpu", n_steps=64, batch_size=32)
    model.learn(total_timesteps=64)
    path = tmp_path_factory.mktemp("ppo") / "ppo_point_nav"
    model.save(path)
    env.close()
    return SB3Policy.load(str(path), "PPO"), model


def test_saved_policy_acts_like_the_trained_one(ppo_policy):
    loaded, model = ppo_policy
    env = gym.make("mppi_gym/PointNav-v0")
    obs, _ = env.reset(seed=0)
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(loaded.act(obs), expected, rtol=1e-6)
    assert env.action_space.contains(np.clip(loaded.act(obs), -1.5, 1.5))
    batch, _ = loaded.predict(np.stack([obs, obs]))
    assert batch.shape == (2, 3)
    env.close()


def test_policy_runs_in_the_evaluation_loop(ppo_policy):
    env = gym.make("mppi_gym/PointNav-v0", max_episode_steps=20)
    result = run_episode(env, ppo_policy[0], seed=1)
    assert result.steps == 20 and "min_clearance" in result.metrics
    env.close()


def test_bad_input():
    with pytest.raises(ValueError, match="unknown algorithm 'DQNN'"):
        algorithm("DQNN")
    # Any model with SB3's observation_space; this one is never asked to predict.
    untrained = types.SimpleNamespace(observation_space=gym.spaces.Box(-1, 1, shape=(23,)))
    policy = SB3Policy(untrained)
    with pytest.raises(ValueError, match=r"observation has shape \(5,\), the policy was trained"):
        policy.act(np.zeros(5))
