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
from mppi_gym.planners import (
    CEM,
    PLANNERS,
    AnnealedMPPI,
    AnnealedSettings,
    CEMSettings,
    PredictiveSampling,
    RiskAwareMPPI,
    RiskSettings,
    SamplingPlanner,
)
from mppi_gym.planners.annealed import annealing_scale
from mppi_gym.planners.cem import elite_fit
from mppi_gym.planners.ps import best_sample
from mppi_gym.planners.risk import aggregate_costs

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


def test_cem_std_keeps_its_smoothing_share_of_the_old_std():
    task = mppi_gym.make_task("mppi_gym/PointNav-v0")
    config = dataclasses.replace(task.mppi, num_samples=16, horizon=CONTROLS.shape[1])
    planner = CEM(task, config, engine="mujoco",
                  planner_settings=CEMSettings(num_elites=3, std_min=0.0, smoothing=0.75))
    old = jnp.full(CONTROLS.shape[1:], 2.0)
    _, std, _ = elite_fit(COSTS, CONTROLS, 3)
    new = planner.update(COSTS, CONTROLS, old).state
    expected = 0.75 * 2.0 + 0.25 * np.asarray(std)
    # The next step's std: this step's, shifted one step along like the plan.
    np.testing.assert_allclose(new, np.concatenate([expected[1:], expected[-1:]]), rtol=1e-5)
    assert CEMSettings().smoothing > 0  # the default keeps part of the old std
    planner.close()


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
                  planner_settings=CEMSettings(num_elites=4, std_min=floor, smoothing=0.0))
    env = gym.make("mppi_gym/PointNav-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(planner.act(obs))
    spread = np.std(np.asarray(planner.last.controls)[2:], axis=0)  # the noisy samples
    assert np.all(spread < np.max(planner.sigma))  # the std shrank from sigma ...
    assert np.all(spread > 0.5 * floor)  # ... but not below its floor
    env.close()
    planner.close()


def test_annealing_shrinks_over_rounds_and_grows_along_the_horizon():
    s = np.stack([np.asarray(annealing_scale(i, 3, 5, 1.0, 1.0))[:, 0] for i in range(3)])
    assert s[0, -1] == pytest.approx(1.0)  # round 0, last step: the drawn noise itself
    assert np.all(np.diff(s, axis=0) < 0) and np.all(np.diff(s, axis=1) > 0)
    np.testing.assert_allclose(s[2, 0], np.exp(-2 / 3 - 4 / 5), rtol=1e-6)


def test_annealed_rolls_out_once_per_round():
    task = mppi_gym.make_task("mppi_gym/PointNav-v0")
    planner = AnnealedMPPI(task, dataclasses.replace(task.mppi, num_samples=32),
                           engine="mujoco", planner_settings=AnnealedSettings(iterations=4))
    rollout, calls = planner.engine.rollout, []
    planner.engine.rollout = lambda *a: calls.append(1) or rollout(*a)  # type: ignore[method-assign]
    planner.act(first_obs())
    assert len(calls) == 4
    planner.close()


def test_risk_aggregates_each_sequence_over_its_variants():
    costs = jnp.asarray([1.0, 4.0, 2.0, 3.0, 0.0, 9.0, 1.0, 1.0])  # S=2 sequences x V=4
    np.testing.assert_allclose(aggregate_costs(costs, 4, "mean", 1.0), [2.5, 2.75])
    np.testing.assert_allclose(aggregate_costs(costs, 4, "worst", 1.0), [4.0, 9.0])
    np.testing.assert_allclose(aggregate_costs(costs, 4, "cvar", 0.5), [3.5, 5.0])
    np.testing.assert_allclose(aggregate_costs(costs, 4, "cvar", 1.0), [2.5, 2.75])
    with pytest.raises(ValueError, match="alpha must lie in"):
        RiskSettings(alpha=0.0)


def test_risk_puts_each_sequence_on_every_variant():
    task = mppi_gym.make_task("mppi_gym/PointNav-v0")
    v = 4
    config = dataclasses.replace(task.mppi, num_samples=64, num_variants=v)
    planner = RiskAwareMPPI(task, config, engine="mujoco",
                            planner_settings=RiskSettings(risk="worst"))
    for _ in range(2):  # the second plan samples around a non-zero warm start
        planner.act(first_obs())
    controls = np.asarray(planner.last.controls).reshape(16, v, config.horizon, planner.nu)
    assert np.all(controls == controls[:, :1])  # sample s V + v: sequence s, variant k mod V
    assert np.any(controls[0] != 0.0) and np.all(controls[1] == 0.0)  # mean, then brake
    assert len(np.unique(controls[:, 0].reshape(16, -1), axis=0)) == 16
    np.testing.assert_allclose(np.asarray(planner.last.weights).sum(), 1.0, rtol=1e-5)
    planner.close()
    with pytest.raises(ValueError, match="must be a multiple of num_variants"):
        RiskAwareMPPI(task, dataclasses.replace(config, num_samples=62), engine="mujoco")


def test_risk_on_one_variant_is_mppi():
    task = mppi_gym.make_task("mppi_gym/PointNav-v0")
    config = dataclasses.replace(task.mppi, num_samples=32, num_variants=1)
    risk, mppi = RiskAwareMPPI(task, config, engine="mujoco"), PLANNERS["mppi"](
        task, config, engine="mujoco")
    obs = first_obs()
    for _ in range(3):
        np.testing.assert_array_equal(risk.act(obs), mppi.act(obs))
    risk.close()
    mppi.close()


def first_obs() -> np.ndarray:
    env = gym.make("mppi_gym/PointNav-v0")
    obs, _ = env.reset(seed=0)
    env.close()
    return obs


@pytest.mark.parametrize("name", ["ps", "cem", "annealed", "risk"])
def test_planner_reaches_the_pointnav_goal(name):
    env = gym.make("mppi_gym/PointNav-v0", goal_distance=2.0)
    task = env.unwrapped.task
    # Risk-aware: 128 sequences on 2 variants each (MPPI itself needs more than 64 samples).
    config = dataclasses.replace(task.mppi, num_samples=256 if name == "risk" else 64,
                                 num_variants=2 if name == "risk" else task.mppi.num_variants)
    planner = PLANNERS[name](task, config, engine="mujoco")
    assert isinstance(planner, SamplingPlanner)
    result = run_episode(env, planner, seed=0)
    assert result.is_success, (result.steps, result.metrics)
    env.close()
    planner.close()
