"""The task's optional hooks for the RL baselines and fabrics: a task without one is refused by
name with what to implement; a task with one is used through it alone (no class names); each
feature map is one ``jax.numpy`` function whose NumPy (MuJoCo C) and MJX inputs agree."""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import PUSHER_XML

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.agents.fabrics.problems import problem_for
from mppi_gym.agents.sb3_features import FEATURE_MAPS, feature_map
from mppi_gym.envs.registry import TASKS, make_task
from mppi_gym.tasks import Task
from mppi_gym.tasks.features import FEATURE_MAP_NAMES, RLFeatures
from mppi_gym.tasks.rewards import GoalRewardWeights, goal_reward_terms


class Pusher(Task):
    """A task with no optional hook at all."""

    goal_dim = 2

    def spec(self) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_string(PUSHER_XML)

    def cost_terms(self, traj, controls, goal):
        return {"goal": jnp.linalg.norm(traj.sensor("tip_pos")[..., :2] - goal, axis=-1)}


class PusherWithFeatures(Pusher):
    """A task whose one feature map reads the tip from MuJoCo C's kinematics."""

    feature_maps = ("tip",)

    def rl_features(self, name):
        if name != "tip":
            return super().rl_features(name)
        model = self.spec().compile()
        data = mujoco.MjData(model)
        tip = model.site("tip").id

        def inputs(obs):
            data.qpos[:] = self.split_obs(obs).qpos
            mujoco.mj_kinematics(model, data)
            return {"tip": data.site_xpos[tip][:2].copy()}

        def compute(obs, arrays):
            to_goal = obs[self.nq + self.nv:self.nq + self.nv + 2] - arrays["tip"]
            return jnp.concatenate([to_goal, jnp.linalg.norm(to_goal)[None]])

        return RLFeatures("tip", 3, compute, inputs)


def test_a_task_without_hooks_is_refused_by_name_with_what_to_implement():
    task = Pusher()
    assert task.goal_test(task.spec().compile()) is None
    with pytest.raises(NotImplementedError, match=r"Pusher defines no RL feature map 'point_nav': "
                                                  r"implement Pusher\.rl_features\(name\)"):
        task.rl_features("point_nav")
    with pytest.raises(ValueError, match=r"feature map 'point_nav' is not one of Pusher's "
                                         r"\(it has none\)"):
        feature_map("point_nav", task)
    with pytest.raises(NotImplementedError, match=r"no fabrics problem for task Pusher: "
                                                  r"implement Pusher\.fabrics_problem\(planner\)"):
        problem_for(task)
    with pytest.raises(NotImplementedError, match="Pusher defines no shaped reward"):
        task.shaped_reward(None, None, None, None)


def test_a_task_of_its_own_gets_a_feature_map_through_its_hook():
    task = PusherWithFeatures()
    assert "tip" not in FEATURE_MAPS  # not a package map: feature_map refuses the name ...
    with pytest.raises(ValueError, match="unknown feature map 'tip'"):
        feature_map("tip", task)
    # ... while the task's own hook gives it, and the SB3 wrapper applies it to NumPy.
    from mppi_gym.agents.sb3_features import FeatureMap

    fmap = FeatureMap(task.rl_features("tip"), task.obs_dim)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(4, task.obs_dim))
    many = fmap(obs)
    assert many.shape == (4, 3) and many.dtype == np.float64
    np.testing.assert_allclose(many, np.stack([fmap(o) for o in obs]), rtol=1e-6, atol=1e-7)
    model = task.spec().compile()
    data = mujoco.MjData(model)
    data.qpos[:] = obs[0, :task.nq]
    mujoco.mj_kinematics(model, data)
    want = obs[0, task.nq + task.nv:] - data.site("tip").xpos[:2]
    np.testing.assert_allclose(many[0], [*want, np.linalg.norm(want)], rtol=1e-6, atol=1e-6)
    with pytest.raises(NotImplementedError, match="PusherWithFeatures defines no RL feature "
                                                  "map 'other'"):
        task.rl_features("other")


def _tasks():
    return {spec.id: make_task(spec.id) for spec in TASKS}


def test_every_package_feature_map_is_a_tasks_own_and_only_its_own():
    offered: set[str] = set()
    for env_id, task in _tasks().items():
        for name in type(task).feature_maps:
            assert name in FEATURE_MAP_NAMES, (env_id, name)
            features = task.rl_features(name)
            assert features.name == name
            obs = gym.make(env_id).reset(seed=0)[0]
            assert feature_map(name, task)(obs).shape == (features.dim,)
            offered.add(name)
        for name in set(FEATURE_MAP_NAMES) - set(type(task).feature_maps):
            with pytest.raises(ValueError, match=f"is not one of {type(task).__name__}'s"):
                feature_map(name, task)
    assert offered == set(FEATURE_MAP_NAMES)


def test_goal_reward_terms_are_one_jnp_function_for_floats_and_traced_arrays():
    w = GoalRewardWeights(clearance=1.0, clearance_margin=0.1)
    args = dict(terminated=False, success=False, contact=True, effort=0.25, weights=w,
                clearance=0.04)
    eager = goal_reward_terms(1.0, 0.8, **args)
    traced = jax.jit(goal_reward_terms, static_argnames="weights")(
        jnp.float32(1.0), jnp.float32(0.8), **{**args, "clearance": jnp.float32(0.04)})
    for name, value in eager.items():
        assert float(traced[name]) == pytest.approx(float(value), abs=1e-6), name
    assert float(eager["progress"]) == pytest.approx(w.progress * (w.gamma * -0.8 + 1.0), 1e-6)
    assert float(eager["clearance"]) == pytest.approx(-(1 - 0.04 / 0.1), 1e-6)
    assert float(eager["contact"]) == -w.contact


@pytest.mark.parametrize("name", ["point_nav", "reach", "reach_links"])
def test_numpy_and_mjx_inputs_give_the_same_features(name):
    """The SB3 side (MuJoCo C kinematics, mj_geomDistance) and the Brax side (MJX kinematics,
    ArmGaps) feed one jnp map: the same features to float32 precision."""
    from mppi_gym.engines.mjx_import import mjx

    env_id = "mppi_gym/PointNav-v0" if name == "point_nav" else "mppi_gym/PandaReach-v0"
    world = gym.make(env_id).unwrapped
    task = world.task
    features = task.rl_features(name)
    assert features.mjx_inputs is not None
    fmap = feature_map(name, task)
    mjx_model = mjx.put_model(world.model)

    @jax.jit
    def on_mjx(qpos, obs):
        data = mjx.make_data(mjx_model).replace(qpos=qpos)
        kin = mjx.kinematics(mjx_model, data) if features.kinematics else None
        return features.compute(obs, features.mjx_inputs(kin, obs))

    rng = np.random.default_rng(1)
    for seed in range(2):
        obs, _ = world.reset(seed=seed)
        for _ in range(3):
            obs, *_ = world.step(rng.uniform(world.action_space.low, world.action_space.high))
        got = np.asarray(on_mjx(jnp.asarray(obs[:task.nq]), jnp.asarray(obs)))
        np.testing.assert_allclose(got, fmap(obs), rtol=1e-5, atol=2e-5)
