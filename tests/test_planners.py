"""The planners on the SamplingPlanner base: each update rule on hand-made costs, and each
planner driving PointNav to its goal through an ordinary episode loop."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import jax.numpy as jnp
import numpy as np
import pytest

import mppi_gym
from mppi_gym.evaluation import run_episode
from mppi_gym.planners import CEM, PLANNERS, CEMSettings, PredictiveSampling, SamplingPlanner
from mppi_gym.planners.cem import elite_fit
from mppi_gym.planners.ps import best_sample

RNG = np.random.default_rng(3)
CONTROLS = jnp.asarray(RNG.normal(size=(6, 4, 2)), dtype=jnp.float32)  # (K, T, nu)
COSTS = jnp.asarray([3.0, 0.5, np.inf, 0.2, 7.0, 1.0], dtype=jnp.float32)


def test_ps_keeps_the_best_finite_sample():
    plan, weights = best_sample(COSTS, CONTROLS)
    np.testing.assert_array_equal(plan, CONTROLS[3])
    np.testing.assert_array_equal(weights, np.eye(6)[3])
    _, none = best_sample(jnp.full(6, jnp.inf), CONTROLS)
    assert not np.any(none)  # no finite cost: nobody carries the plan


def test_cem_fits_mean_and_std_of_the_elites():
    mean, std, weights = elite_fit(COSTS, CONTROLS, 3)
    elites = np.asarray(CONTROLS)[[3, 1, 5]]  # the three lowest costs
    np.testing.assert_allclose(mean, elites.mean(0), rtol=1e-6)
    np.testing.assert_allclose(std, elites.std(0), rtol=1e-5)
    np.testing.assert_allclose(weights, [0, 1 / 3, 0, 1 / 3, 0, 1 / 3], rtol=1e-6)
    # An infinite cost among the n lowest is no elite: only two of the three are finite.
    mean, _, weights = elite_fit(jnp.asarray([np.inf, 1.0, np.inf, np.inf, 2.0, np.inf]),
                                 CONTROLS, 3)
    np.testing.assert_allclose(weights, [0, 0.5, 0, 0, 0.5, 0])
    np.testing.assert_allclose(mean, np.asarray(CONTROLS)[[1, 4]].mean(0), rtol=1e-6)


def test_cem_settings_are_checked():
    with pytest.raises(ValueError, match="elite_fraction must lie in"):
        CEMSettings(elite_fraction=0.0)
    with pytest.raises(TypeError, match="CEMSettings has no field 'elites'"):
        CEMSettings(elites=3)  # type: ignore[call-arg]
    assert CEMSettings(elite_fraction=0.25).elites(64) == 16
    assert CEMSettings(num_elites=5).elites(64) == 5
    with pytest.raises(ValueError, match="num_elites=65 exceeds num_samples=64"):
        CEMSettings(num_elites=65).elites(64)


def test_a_planner_refuses_another_planners_settings():
    task = mppi_gym.make_task("mppi_gym/PointNav-v0")
    with pytest.raises(TypeError, match="CEM takes planner_settings of type CEMSettings"):
        CEM(task, engine="mujoco", planner_settings=PredictiveSampling.Settings())


def test_cem_std_follows_the_elites_down_to_its_floor():
    task = mppi_gym.make_task("mppi_gym/PointNav-v0")
    config = dataclasses.replace(task.mppi, num_samples=32)
    floor = 0.3
    planner = CEM(task, config, engine="mujoco",
                  planner_settings=CEMSettings(num_elites=4, std_min=floor))
    env = gym.make("mppi_gym/PointNav-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(planner.act(obs))
    spread = np.std(np.asarray(planner.last.controls)[2:], axis=0)  # the noisy samples
    assert np.all(spread < np.max(planner.sigma))  # the std shrank from sigma ...
    assert np.all(spread > 0.5 * floor)  # ... but not below its floor
    env.close()
    planner.close()


@pytest.mark.parametrize("name", ["ps", "cem"])
def test_planner_reaches_the_pointnav_goal(name):
    env = gym.make("mppi_gym/PointNav-v0", goal_distance=2.0)
    task = env.unwrapped.task
    planner = PLANNERS[name](task, dataclasses.replace(task.mppi, num_samples=64),
                             engine="mujoco")
    assert isinstance(planner, SamplingPlanner)
    result = run_episode(env, planner, seed=0)
    assert result.is_success, (result.steps, result.metrics)
    env.close()
    planner.close()
