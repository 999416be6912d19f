"""Brax PPO's shaped reward and feature maps are the Gymnasium world's, computed in JAX.

Same start, same actions: the Brax env's shaped reward per step is ``gym.make(id,
reward="shaped")``'s, its ``done`` the world's ``terminated``, and its observation
``sb3_features.feature_map(...)`` of the world's observation. Tolerance 1e-4 (absolute, 1e-5
relative): float32 MJX against float64 MuJoCo C measured at most 5e-6 on the rewards (2e-5 on a
success step of 11.4) and 3e-6 on the features over these steps, while a wrong discount, weight
or term changes a reward by 1e-2 or more. The actions avoid what MJX and MuJoCo C do
differently (obstacle contacts; the Panda's velocity servos at their force limit, where MuJoCo
C's implicitfast drops the clamped actuators' damping from the implicit step and MJX keeps it),
so both follow one trajectory. MJX on a CPU compiles slowly: one env and one jitted step per
task, a few steps each.
"""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("brax")

import jax
import jax.numpy as jnp

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.brax_ppo import (
    TaskBraxEnv,
    initial_checkpoint,
    load_policy,
    policy_from_checkpoint,
    save_policy,
    to_ctrl,
)
from mppi_gym.agents.sb3_features import feature_map
from mppi_gym.evaluate.loading import load_agent, parse_agent_spec
from mppi_gym.tasks.rewards import GoalRewardWeights

POINT_NAV, PANDA_REACH = "mppi_gym/PointNav-v0", "mppi_gym/PandaReach-v0"
# PointNav seed 1: driving straight at the goal reaches it (step 57) without touching an
# obstacle; PandaReach seed 3: smooth joint-velocity commands below the servos' force limits.
# PandaReach trains on the arm-aware map with the clearance term (margin 0.5 m here, so that it
# pays on every step of these obstacle-free actions); the hand-only map is checked beside it.
CASES = {POINT_NAV: ("point_nav", 1, 60), PANDA_REACH: ("reach_links", 3, 8)}
EXTRA_FEATURES = {PANDA_REACH: "reach"}
RTOL, ATOL = 1e-5, 1e-4


def _weights(env_id: str):
    """The task's shaped weights with PPO's discount, as train_brax.py passes them."""
    probe = gym.make(env_id, reward="shaped")
    weights = dataclasses.replace(probe.unwrapped.reward_weights, gamma=0.97)
    if env_id == PANDA_REACH:
        weights = dataclasses.replace(weights, clearance=1.0, clearance_margin=0.5)
    probe.close()
    return weights


class Pair:
    """One task's Brax env (one layout: the world's seed) and its jitted reset and step."""

    def __init__(self, env_id: str) -> None:
        self.env_id = env_id
        self.features, self.seed, self.steps = CASES[env_id]
        self.weights = _weights(env_id)
        self.env = TaskBraxEnv(env_id, layouts=1, layout_seed=self.seed, reward="shaped",
                               reward_weights=self.weights, features=self.features)
        self.reset, self.step = jax.jit(self.env.reset), jax.jit(self.env.step)
        self.extra = None  # (name, jitted features_of) of a second map on the same states
        if env_id in EXTRA_FEATURES:
            other = TaskBraxEnv(env_id, layouts=1, layout_seed=self.seed,
                                features=EXTRA_FEATURES[env_id])
            self.extra = (EXTRA_FEATURES[env_id], jax.jit(other.features_of))

    def world(self) -> gym.Env:
        return gym.make(self.env_id, reward="shaped", reward_weights=self.weights)

    def action(self, i: int, obs: np.ndarray, task) -> np.ndarray:
        """Brax's action in [-1, 1] at step ``i``."""
        if self.env_id == POINT_NAV:  # full speed at the goal, no turning
            parts = task.split_obs(obs)
            d = parts.goal - parts.qpos[:2]
            return np.r_[d / np.abs(d).max(), 0.0].astype(np.float32)
        return (0.5 * np.sin(0.3 * i + np.arange(7))).astype(np.float32)

    def ctrl(self, action: np.ndarray) -> np.ndarray:
        """The world's action for Brax's."""
        return np.asarray(to_ctrl(jnp.asarray(action), self.env.action_low,
                                   self.env.action_high), dtype=np.float64)


@pytest.fixture(scope="module", params=[POINT_NAV, PANDA_REACH], ids=["PointNav", "PandaReach"])
def pair(request) -> Pair:
    return Pair(request.param)


def test_shaped_reward_and_features_follow_the_gymnasium_world(pair):
    world = pair.world()
    task = world.unwrapped.task
    fmap = feature_map(pair.features, task)
    obs, _ = world.reset(seed=pair.seed)
    state = pair.reset(jax.random.PRNGKey(0))
    assert state.obs.shape == (fmap.dim,) == (pair.env.observation_size,)
    np.testing.assert_allclose(np.asarray(state.obs), fmap(obs), rtol=RTOL, atol=ATOL)
    rewards, clearances, terminated, info = [], [], False, {}
    for i in range(pair.steps):
        action = pair.action(i, obs, task)
        state = pair.step(state, jnp.asarray(action))
        obs, reward, terminated, _, info = world.step(pair.ctrl(action))
        assert info["contact_count"] == 0, "these actions must not touch an obstacle"
        rewards.append(reward)
        np.testing.assert_allclose(float(state.reward), reward, rtol=RTOL, atol=ATOL,
                                   err_msg=f"step {i}")
        np.testing.assert_allclose(np.asarray(state.obs), fmap(obs), rtol=RTOL, atol=ATOL,
                                   err_msg=f"step {i}")
        assert float(state.done) == float(terminated), f"step {i}"
        if pair.extra is not None:
            name, features_of = pair.extra
            data = state.pipeline_state
            raw = jnp.concatenate([data.qpos, data.qvel, pair.env._starts[0, task.nq + task.nv:]])
            np.testing.assert_allclose(np.asarray(features_of(data, raw)),
                                       feature_map(name, task)(obs), rtol=RTOL, atol=ATOL,
                                       err_msg=f"step {i} {name}")
        terms = {k: float(state.metrics[f"reward_{k}"]) for k in
                 ("progress", "success", "contact", "clearance", "effort", "time")}
        clearances.append(terms["clearance"])
        np.testing.assert_allclose(sum(terms.values()), float(state.reward), atol=1e-5)
        for name, value in terms.items():
            np.testing.assert_allclose(value, info[f"reward_{name}"], rtol=RTOL, atol=ATOL,
                                       err_msg=f"step {i} {name}")
        if terminated:
            break
    assert np.ptp(rewards) > 0.1, "the robot should move, and its reward change"
    if pair.weights.clearance:
        assert np.ptp(clearances) > 1e-3, "the arm's gap should change the clearance term"
    if pair.env_id == POINT_NAV:
        assert terminated and info["is_success"], "the straight drive should reach the goal"
        assert float(state.metrics["success"]) == 1.0
        assert float(state.metrics["reward_success"]) == pair.weights.success
        # Stepping on without a reset: an absorbing end (done stays, nothing more is paid).
        after = pair.step(state, jnp.asarray(action))
        assert float(after.done) == 1.0 and float(after.reward) == 0.0
        assert float(after.metrics["success"]) == 0.0
    world.close()


def test_a_step_from_the_start_state_begins_a_fresh_episode(pair):
    """Brax's auto-reset puts back only pipeline_state and obs: the flags of the episode that
    ended must not leak into the next one (the first step pays what a fresh start pays)."""
    first = pair.reset(jax.random.PRNGKey(0))
    action = jnp.asarray(pair.action(0, np.asarray(pair.env._starts[0]), pair.env.task))
    fresh = pair.step(first, action)
    ended = first.replace(info={**first.info, "touched": jnp.ones(()), "ended": jnp.ones(())})
    again = pair.step(ended, action)
    assert float(again.done) == float(fresh.done) == 0.0
    assert float(again.reward) == float(fresh.reward) != 0.0
    assert float(again.info["touched"]) == 0.0


def test_bad_options_are_named():
    with pytest.raises(ValueError, match=r"reward must be one of 'cost', 'shaped', got 'sparse'"):
        TaskBraxEnv(POINT_NAV, reward="sparse")
    with pytest.raises(ValueError, match="unknown feature map 'polar'"):
        TaskBraxEnv(POINT_NAV, layouts=1, features="polar")
    with pytest.raises(ValueError, match=r"feature map 'reach' is not one of PointNavTask's "
                                         r"\(its maps: point_nav\)"):
        TaskBraxEnv(POINT_NAV, layouts=1, features="reach")
    with pytest.raises(ValueError, match="pass reward to TaskBraxEnv itself"):
        TaskBraxEnv(POINT_NAV, {"reward": "shaped"}, layouts=1)
    with pytest.raises(ValueError, match=r"clearance term .* has no JAX version in "
                                         r"TaskBraxEnv for PointNavTask"):
        TaskBraxEnv(POINT_NAV, layouts=1, reward="shaped",
                    reward_weights=GoalRewardWeights(clearance=1.0))
    with pytest.raises(ValueError, match=r"feature map 'push' has no JAX version in TaskBraxEnv "
                                         r"\(those of PandaPushTask with one: none\)"):
        TaskBraxEnv("mppi_gym/PandaPush-v0", layouts=1, features="push")


def test_checkpoint_records_reward_and_features_and_eval_applies_the_map(tmp_path):
    world = gym.make(POINT_NAV)
    space = world.action_space
    ckpt = initial_checkpoint(POINT_NAV, 23, space.low, space.high, hidden=(8,),
                              reward="shaped", features="point_nav")
    assert ckpt.input_size == 20
    path = tmp_path / "pn.npz"
    save_policy(policy_from_checkpoint(ckpt), path)
    with np.load(path) as archive:
        meta = json.loads(str(archive["meta"]))
    assert (meta["reward"], meta["features"], meta["input_size"]) == ("shaped", "point_nav", 20)
    loaded = load_agent(parse_agent_spec(f"brax:{path}"), world)
    assert loaded.settings["features"] == "point_nav"
    assert loaded.settings["trained_reward"] == "shaped"
    policy = loaded.policy
    obs, _ = world.reset(seed=0)
    fmap = feature_map("point_nav", world.unwrapped.task)
    assert policy.features is not None and policy.features.name == "point_nav"
    # The same network fed the map's output by hand: act must apply the map first.
    on_features = policy_from_checkpoint(dataclasses.replace(
        ckpt, obs_size=fmap.dim, features=None, input_size=None))
    np.testing.assert_array_equal(policy.act(obs), on_features.act(fmap(obs)))
    assert not np.array_equal(on_features.act(fmap(obs)), on_features.act(obs[:fmap.dim]))
    np.testing.assert_array_equal(policy.act(obs), load_policy(path).act(obs))
    with pytest.raises(ValueError, match="trained on"):
        policy.act(obs[:-1])
    other = gym.make(PANDA_REACH)
    with pytest.raises(ValueError, match=f"was trained on {POINT_NAV}, not on {PANDA_REACH}"):
        load_agent(parse_agent_spec(f"brax:{path}"), other)
    other.close()
    world.close()
