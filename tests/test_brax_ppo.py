"""Brax PPO on the MJX copy: the Brax env is the Gymnasium world, the policy is an agent.

PointNav is small enough for MJX on a CPU (a few ms per batched step), so the env equivalence
and a short training run (which only has to run and give a usable agent, not to learn) fit here.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("brax")

import jax
import jax.numpy as jnp

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.brax_ppo import (
    PPOConfig,
    TaskBraxEnv,
    check_devices,
    device_record,
    to_ctrl,
    train_ppo,
    training_devices,
)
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
    assert metrics["training/devices"] == 1  # every local device: this CPU's one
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


def test_training_uses_every_local_device_and_records_them():
    devices = training_devices()
    assert devices == jax.local_devices() and len(devices) == 1  # a CPU: one device
    record = device_record(devices)
    assert record["device_count"] == 1 and record["device_kinds"] == ["cpu"]
    assert record["devices"] == [str(devices[0])]
    with pytest.raises(ValueError, match=r"devices must be an int from 1 to the 1 local cpu "
                                         r"device\(s\), got 2"):
        training_devices(2)
    with pytest.raises(ValueError, match="got 0"):
        training_devices(0)


def test_a_batch_that_does_not_split_over_the_devices_is_refused():
    check_devices(PPOConfig(num_envs=8, batch_size=8), 4)  # 2 envs and samples a device
    with pytest.raises(ValueError, match=r"num_envs 6 does not split over 4 devices .* "
                                         r"multiple of 4 \(4 or 8\)"):
        check_devices(PPOConfig(num_envs=6, batch_size=6, num_minibatches=2), 4)
    with pytest.raises(ValueError, match=r"batch_size 6 does not split over 4 devices"):
        check_devices(PPOConfig(num_envs=4, batch_size=6, num_minibatches=2), 4)


TWO_DEVICES = """
import pytest
from mppi_gym.agents.brax_ppo import PPOConfig, TaskBraxEnv, train_ppo, training_devices
assert len(training_devices()) == 2 and len(training_devices(1)) == 1
with pytest.raises(ValueError, match="num_envs 3 does not split over 2 devices"):
    train_ppo(TaskBraxEnv("mppi_gym/PointNav-v0", layouts=1),
              PPOConfig(num_envs=3, batch_size=3, num_minibatches=1))
print("ok")
"""


def _two_devices(args: list[str]) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
           "JAX_PLATFORMS": "cpu"}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          timeout=120, cwd=Path(__file__).resolve().parents[1])


def test_two_host_devices_are_used_and_an_odd_batch_refused_before_compiling():
    """Two CPU devices exist only in a process started with XLA's flag for them. Training on
    both compiles for over a minute on this CPU (checked by hand: PointNav trains on two,
    ``training/devices`` 2), so this checks that both are found and that a batch they cannot
    split is refused, by ``train_ppo`` and by the script, before anything compiles."""
    done = _two_devices(["-c", TWO_DEVICES])
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-2000:]
    script = ["scripts/train_brax.py", "mppi_gym/PointNav-v0", "--json", os.devnull]
    for extra, message in (
            (["--num-envs", "6", "--batch-size", "3", "--num-minibatches", "2"],
             "batch_size 3 does not split over 2 devices (Brax PPO gives each device "
             "batch_size / 2): use a multiple of 2 (2 or 4), or fewer devices"),
            (["--devices", "3"], "devices must be an int from 1 to the 2 local cpu device(s), "
                                 "got 3")):
        done = _two_devices([*script, *extra])
        assert done.returncode == 2 and message in done.stderr, done.stderr[-2000:]
