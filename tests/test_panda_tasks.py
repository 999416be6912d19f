"""Panda tasks: the paper's push cost and metric by hand, episode layouts, and MPPI success."""

from __future__ import annotations

import math

import gymnasium as gym
import jax.numpy as jnp
import numpy as np
import pytest

from mppi_gym.engines.base import SensorLayout, Trajectory
from mppi_gym.envs import make_task
from mppi_gym.settings import MujocoSettings
from mppi_gym.tasks import wrap_angle
from mppi_gym.tasks.panda_push import PandaPushTask, push_metric
from mppi_gym.tasks.panda_reach import NUM_OBSTACLES, PandaReachTask


def push_traj(task: PandaPushTask, tip, block, block_yaw, zaxis=(0.0, 0.0, -1.0)) -> Trajectory:
    """A (1, 1) trajectory whose sensors read the given tip, block pose and stick axis."""
    layout: SensorLayout = task.layout
    sens = np.zeros((1, 1, layout.entries[-1][1] + layout.entries[-1][2]))
    sens[..., layout.slice("ee_pos")] = tip
    sens[..., layout.slice("ee_zaxis")] = zaxis
    sens[..., layout.slice("object_pos")] = block
    sens[..., layout.slice("object_xaxis")] = (math.cos(block_yaw), math.sin(block_yaw), 0.0)
    return Trajectory(qpos=np.zeros((1, 1, task.nq)), qvel=np.zeros((1, 1, task.nv)),
                      sensordata=sens, layout=layout)


@pytest.fixture(scope="module")
def push_task():
    return PandaPushTask()


def test_push_cost_terms_by_hand(push_task):
    w = push_task.weights
    goal = jnp.array([0.5, 0.3, 0.5])
    # Tip 0.1 m behind the block, on the far side from the goal: alpha = pi, no align cost.
    traj = push_traj(push_task, tip=(0.5, -0.1, 0.035), block=(0.5, 0.0, 0.025), block_yaw=0.2)
    terms = {k: float(v[0, 0]) for k, v in push_task.cost_terms(traj, None, goal).items()}
    assert terms["robot_to_object"] == pytest.approx(w.robot_to_object * 0.1, rel=1e-6)
    assert terms["object_to_goal"] == pytest.approx(w.object_to_goal * 0.3, rel=1e-6)
    assert terms["object_yaw"] == pytest.approx(w.object_yaw * 0.3, rel=1e-5)
    assert terms["push_align"] == pytest.approx(0.0, abs=1e-4)  # 1e-6 guards the division
    assert terms["ee_height"] == pytest.approx(w.ee_height * 0.01, rel=1e-4)
    assert terms["ee_tilt"] == pytest.approx(0.0, abs=1e-9)
    # On the goal side alpha = 0: the align cost is 2 w_a; a tilted stick costs w_eer sin(tilt).
    tilt = 0.3
    traj = push_traj(push_task, tip=(0.5, 0.1, 0.025), block=(0.5, 0.0, 0.025), block_yaw=0.0,
                     zaxis=(math.sin(tilt), 0.0, -math.cos(tilt)))
    terms = {k: float(v[0, 0]) for k, v in push_task.cost_terms(traj, None, goal).items()}
    assert terms["push_align"] == pytest.approx(2 * w.push_align, abs=1e-4)
    assert terms["ee_tilt"] == pytest.approx(w.ee_tilt * math.sin(tilt), rel=1e-5)


def test_yaw_error_wraps():
    assert float(wrap_angle(jnp.asarray(2 * np.pi - 0.1))) == pytest.approx(-0.1, abs=1e-6)
    assert float(wrap_angle(jnp.asarray(-np.pi / 2))) == pytest.approx(-np.pi / 2, abs=1e-6)


def test_push_metric_is_the_papers():
    assert push_metric(0.01, -0.02, 0.5) == pytest.approx(1.5 * 0.03 + 0.005)


def test_push_world_draws_its_block():
    env = gym.make("mppi_gym/PandaPush-v0")
    masses = set()
    for seed in range(4):
        env.reset(seed=seed)
        masses.add(round(float(env.unwrapped.model.body("object").mass[0]), 6))
    assert len(masses) == 4 and all(0.35 <= m <= 0.65 for m in masses)
    env.reset(seed=1)
    first = float(env.unwrapped.model.body("object").mass[0])
    env.reset(seed=1)
    assert float(env.unwrapped.model.body("object").mass[0]) == first
    with pytest.raises(ValueError, match="goal_pose must be one of"):
        gym.make("mppi_gym/PandaPush-v0", goal_pose=3)
    env.close()


def test_reach_layout():
    env = gym.make("mppi_gym/PandaReach-v0")
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        goal = obs[14:17]
        obstacles = obs[17:].reshape(NUM_OBSTACLES, 4)
        assert np.all((obstacles[:, 3] >= 0.05) & (obstacles[:, 3] <= 0.12))
        gaps = np.linalg.norm(obstacles[:, :3] - goal, axis=1) - obstacles[:, 3]
        assert np.all(gaps >= 0.1 - 1e-9)
        model = env.unwrapped.model
        for i, (x, y, z, _) in enumerate(obstacles):
            np.testing.assert_allclose(model.geom(f"obstacle{i}").pos, [x, y, z])
        _, _, _, _, info = env.step(np.zeros(7, dtype=np.float32))
        assert info["contact_count"] == 0 and info["min_clearance"] > 0
    env.close()


@pytest.mark.parametrize(("env_id", "kwargs", "seed"),
                         [("mppi_gym/PandaPush-v0", {"goal_pose": 2}, 0),
                          ("mppi_gym/PandaReach-v0", {}, 1)])
def test_mppi_solves_the_panda_tasks(env_id, kwargs, seed):
    """One seeded episode each on the task defaults with the CPU engine."""
    from mppi_gym.agents import MPPIAgent
    from mppi_gym.evaluation import run_episode

    env = gym.make(env_id, **kwargs)
    agent = MPPIAgent(env.unwrapped.task, engine="mujoco")
    result = run_episode(env, agent, seed)
    env.close()
    agent.close()
    assert result.is_success, result.metrics
    if env_id.startswith("mppi_gym/PandaPush"):
        assert result.metrics["final_cost"] <= 0.02
    else:
        assert result.metrics["contact_count"] == 0


def test_symmetric_yaw_error():
    from mppi_gym.tasks.panda_push_objects import symmetric_yaw_error

    assert symmetric_yaw_error(np.pi / 2 + 0.1, 4) == pytest.approx(0.1)  # a square: 90 deg = 0
    assert symmetric_yaw_error(np.pi - 0.1, 2) == pytest.approx(-0.1)  # a rectangle: 180 deg = 0
    assert symmetric_yaw_error(np.pi / 2, 1) == pytest.approx(np.pi / 2)  # no symmetry
    assert symmetric_yaw_error(2.0, 0) == 0.0  # round


@pytest.mark.parametrize("name", list("ABCDE"))
def test_objects_sensors_read_the_drawn_frame(name):
    """The cost's object pose is the body frame even where MuJoCo turns the inertial frame."""
    env = gym.make("mppi_gym/PandaPushObjects-v0", object=name, goal=1)
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    model, data = u.model, u.data
    adr = model.joint("object").qposadr[0]
    w, _, _, z = data.qpos[adr + 3:adr + 7]
    yaw = 2 * np.arctan2(z, w)
    xaxis = data.sensor("object_xaxis").data
    assert np.arctan2(xaxis[1], xaxis[0]) == pytest.approx(yaw, abs=1e-9)
    np.testing.assert_allclose(data.sensor("object_pos").data[:2], data.qpos[adr:adr + 2])
    np.testing.assert_allclose(obs[-3:], [0.55, 0.10, np.pi / 4])
    env.close()


def test_objects_bad_input():
    with pytest.raises(ValueError, match="object must be one of A, B, C, D, E"):
        gym.make("mppi_gym/PandaPushObjects-v0", object="F")
    with pytest.raises(ValueError, match="goal must be 0, 1, 2 or None"):
        gym.make("mppi_gym/PandaPushObjects-v0", goal=5)


@pytest.mark.parametrize("env_id", ["mppi_gym/PandaPush-v0", "mppi_gym/PandaReach-v0"])
def test_fused_planner_copy_has_the_worlds_dynamics(env_id):
    """planner_compiler fuses joint-less bodies (fewer GPU kernel levels), nothing else."""
    from mppi_gym.engines import State, make_engine

    task = make_task(env_id)
    world, planner = task.spec().compile(), task.planner_spec().compile()
    assert planner.nbody < world.nbody and (planner.nq, planner.nv) == (world.nq, world.nv)
    rng = np.random.default_rng(0)
    controls = rng.uniform(-1.0, 1.0, (2, 20, world.nu))
    state = State(world.qpos0.copy(), np.zeros(world.nv))
    state.qpos[world.joint("panda/joint4").qposadr[0]] = -2.0  # inside joint4's range
    trajs = []
    for model in (world, planner):
        engine = make_engine("mujoco", [model], 2, 20, task.substeps, MujocoSettings(nthread=1))
        traj = engine.rollout(state, controls)
        trajs.append([np.array(x) for x in (traj.qpos, traj.qvel, traj.sensordata)])
        engine.close()
    for a, b in zip(*trajs, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    assert np.abs(trajs[0][0][:, -1] - trajs[0][0][:, 0]).max() > 0.1, "the arm did not move"


def test_reach_layouts_leave_the_goal_reachable(monkeypatch):
    """Seed 73 of the first sampler put every IK solution at its goal inside an obstacle; the
    sampler now redraws such layouts, and only those (the others keep their seeds' layouts)."""
    env = gym.make("mppi_gym/PandaReach-v0")
    task = env.unwrapped.task
    checked = PandaReachTask.goal_is_reachable
    draws = {}
    for patched in (False, True):
        if patched:
            monkeypatch.setattr(PandaReachTask, "goal_is_reachable", lambda *a: True)
        for seed in (0, 1, 73):
            parts = task.split_obs(env.reset(seed=seed)[0])
            draws[patched, seed] = (parts.goal.copy(), parts.scene.copy())
    for seed in (0, 1):
        np.testing.assert_array_equal(draws[False, seed][0], draws[True, seed][0])
    model = env.unwrapped.model
    old_goal, old_scene = draws[True, 73]
    assert not checked(task, task.with_scene(model, old_scene), old_goal)
    new_goal, new_scene = draws[False, 73]
    assert not np.array_equal(new_goal, old_goal)
    assert checked(task, task.with_scene(model, new_scene), new_goal)
    env.close()


def test_mesh_objects_plan_on_warp_with_nominal_mesh_sizes():
    """MuJoCo Warp shares meshes between worlds: the 12-gon prism keeps its nominal size in
    the warp planner's variants (said in a warning) and still varies on mujoco."""
    pytest.importorskip("mujoco_warp")
    import dataclasses

    from mppi_gym.agents import MPPIAgent

    env = gym.make("mppi_gym/PandaPushObjects-v0", object="C", goal=0)
    task = env.unwrapped.task
    assert "object" in task.planner_randomization(varies_meshes=True).geom_size
    config = dataclasses.replace(task.mppi, num_samples=16, horizon=2)
    with pytest.warns(UserWarning, match=r"keep the nominal size of mesh geoms \['object'\]"):
        agent = MPPIAgent(task, config, engine="warp",
                          settings=dataclasses.replace(task.planner.warp, device="cpu"))
    try:
        assert "object" not in agent.randomization.geom_size
        assert agent.randomization.geom_friction == task.randomization.geom_friction
        assert agent.randomization.body_mass == task.randomization.body_mass
        obs, _ = env.reset(seed=0)
        action = agent.act(obs)
        assert action.shape == (7,) and np.all(np.isfinite(action))
    finally:
        agent.close()
        env.close()


@pytest.mark.parametrize(("env_id", "kwargs"),
                         [("mppi_gym/PandaReach-v0", {}),
                          ("mppi_gym/PandaPush-v0", {}),
                          ("mppi_gym/PandaPushObjects-v0", {"object": "C"})])
def test_every_panda_task_plans_on_mjx(env_id, kwargs):
    """The same cost on the MJX engine: one short plan per task (MJX on a CPU needs ~40 s for
    it, so the tables run mjx on a GPU only). Object C is a mesh, which MJX varies in size."""
    import dataclasses

    from mppi_gym.agents import MPPIAgent

    env = gym.make(env_id, **kwargs)
    task = env.unwrapped.task
    config = dataclasses.replace(task.mppi, num_samples=16, horizon=2)
    agent = MPPIAgent(task, config, engine="mjx")
    try:
        obs, _ = env.reset(seed=0)
        action = agent.act(obs)
        space = env.action_space
        assert np.all(np.isfinite(action))
        assert np.all(action >= space.low) and np.all(action <= space.high)
        d = agent.last
        assert d.num_finite == 16 and np.ptp(np.asarray(d.costs)) > 0
        final = np.asarray(d.rollouts.qpos)[:, -1]
        assert np.unique(np.round(final, 6), axis=0).shape[0] > 1, "samples must differ"
    finally:
        agent.close()
        env.close()
