"""Adding a planner is one class: a toy one, defined here outside the package, runs a whole
PointNav episode on the SamplingPlanner base."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import jax.numpy as jnp
import numpy as np

from mppi_gym.evaluation import run_episode
from mppi_gym.planners import PlanUpdate, SamplingPlanner
from mppi_gym.settings import settings


@settings
class BestFewSettings:
    count: int = 2  # how many of the lowest-cost samples are averaged


class BestFew(SamplingPlanner):
    """The plan is the plain mean of the ``count`` lowest-cost samples."""

    name = "best-few"
    Settings = BestFewSettings

    def init_state(self, dtype):
        return ()

    def update(self, costs, controls, state):
        n = self.planner_settings.count
        chosen = jnp.zeros(costs.shape[0], bool).at[jnp.argsort(costs)[:n]].set(True)
        weights = jnp.where(chosen & jnp.isfinite(costs), 1.0 / n, 0.0)
        return PlanUpdate(jnp.einsum("k,ktu->tu", weights, controls), state, weights)


def test_a_planner_defined_outside_the_package_runs_an_episode():
    env = gym.make("mppi_gym/PointNav-v0", goal_distance=2.0)
    task = env.unwrapped.task
    planner = BestFew(task, dataclasses.replace(task.mppi, num_samples=64), engine="mujoco",
                      planner_settings=BestFewSettings(count=3))
    result = run_episode(env, planner, seed=0)
    assert result.steps > 1 and np.isfinite(result.episode_return)
    last = planner.last
    costs, controls = np.asarray(last.costs), np.asarray(last.controls)
    best = np.argsort(costs)[:3]
    np.testing.assert_allclose(np.asarray(last.weights)[best], 1 / 3)
    expected = np.clip(controls[best].mean(0), planner.low, planner.high)
    np.testing.assert_allclose(last.plan, expected, rtol=1e-5, atol=1e-6)
    env.close()
    planner.close()
