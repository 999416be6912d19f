"""Mobile pushing tasks: Gymnasium conformance, bad options, success metrics, the robots'
physics and a short MPPI run on each that makes progress."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from mppi_gym.robots import attach_robot
from mppi_gym.robots.mobile import COLLISION, diff_drive_spec

IDS = ["mppi_gym/OmniPushBox-v0", "mppi_gym/OmniPushSphere-v0", "mppi_gym/DiffDrivePushBox-v0"]


@pytest.mark.parametrize("env_id", IDS)
def test_bad_options_raise(env_id):
    with pytest.raises(ValueError, match="start must be one of 'A', 'B', got 'C'"):
        gym.make(env_id, start="C")
    with pytest.raises(ValueError, match="unreachable: the object must end within"):
        gym.make(env_id, goal=(4.0, 0.0, 0.0))
    obstacle = gym.make(env_id).unwrapped.task.obstacles[0]
    with pytest.raises(ValueError, match=f"would overlap obstacle '{obstacle.name}'"):
        gym.make(env_id, goal=(*obstacle.pos, 0.0))
    with pytest.raises(ValueError, match="goal must be 3 finite numbers"):
        gym.make(env_id, goal=(1.0, 0.0))


def _place_object(env, dx: float, yaw: float) -> dict:
    """Put the object ``dx`` m beside the goal at ``yaw`` (robot left where it is), step once."""
    u = env.unwrapped
    obs, _ = env.reset(seed=0)
    goal = u.task.split_obs(obs).goal
    qpos, qvel = u.data.qpos.copy(), np.zeros(u.model.nv)
    adr = u.model.joint("object").qposadr[0]
    qpos[adr:adr + 2] = goal[:2] + np.array([0.0, dx])
    qpos[adr + 3:adr + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    u.set_state(qpos, qvel)
    return env.step(np.zeros(u.task.nu))[4]


@pytest.mark.parametrize("env_id", ["mppi_gym/OmniPushBox-v0", "mppi_gym/DiffDrivePushBox-v0"])
def test_box_success_metric(env_id):
    env = gym.make(env_id)
    info = _place_object(env, 0.0, 0.0)
    assert info["is_success"] and info["goal_reached"] and info["time_to_success"] > 0
    assert info["position_error"] < 0.01 and info["contact_count"] == 0
    info = _place_object(env, 0.0, math.pi / 2 + 0.05)  # a square: a quarter turn is no error
    assert info["is_success"] and info["yaw_error"] == pytest.approx(0.05, abs=0.01)
    info = _place_object(env, 0.1, 0.0)
    assert not info["is_success"] and info["position_error"] == pytest.approx(0.1, abs=0.01)
    assert "time_to_success" not in info
    info = _place_object(env, 0.0, 0.3)
    assert not info["is_success"] and info["yaw_error"] == pytest.approx(0.3, abs=0.01)
    env.close()


def _place_ball(env, dx: float, dy: float, speed: float = 0.0) -> dict:
    """Put the ball (dx, dy) m from the goal rolling at ``speed`` along x, step once."""
    u = env.unwrapped
    obs, _ = env.reset(seed=0)
    goal = u.task.split_obs(obs).goal
    qpos, qvel = u.data.qpos.copy(), np.zeros(u.model.nv)
    adr = u.model.joint("object").qposadr[0]
    qpos[adr:adr + 2] = goal[:2] + np.array([dx, dy])
    qvel[u.model.joint("object").dofadr[0]] = speed
    u.set_state(qpos, qvel)
    return env.step(np.zeros(u.task.nu))[4]


def test_sphere_success_is_between_the_walls():
    """Success: the whole ball between the walls (not within a radius of the goal), at rest."""
    env = gym.make("mppi_gym/OmniPushSphere-v0")
    task = env.unwrapped.task
    half_x, half_y = task.goal_region
    walls = task.obstacles
    # The region is the walls' length and the gap between their inner faces less the radius.
    assert half_x == pytest.approx(walls[0].half[0])
    inner = walls[0].pos[1] - walls[0].half[1]
    assert half_y == pytest.approx(inner - task.obj_size[0])
    assert _place_ball(env, 0.0, 0.0)["is_success"]
    # 0.15 m off the goal point but between the walls: a success a 0.1 m radius would miss.
    info = _place_ball(env, 0.0, 0.15)
    assert info["is_success"] and info["position_error"] == pytest.approx(0.15, abs=0.01)
    assert _place_ball(env, 0.25, 0.0)["is_success"]
    assert not _place_ball(env, 0.0, half_y + 0.03)["is_success"]  # partly over a wall
    assert not _place_ball(env, half_x + 0.05, 0.0)["is_success"]  # past the walls' end
    assert not _place_ball(env, -half_x - 0.05, 0.0)["is_success"]  # short of them
    info = _place_ball(env, 0.0, 0.0, speed=0.5)  # rolling through
    assert not info["is_success"] and info["object_speed"] > task.max_speed
    env.close()


def test_push_cost_extensions():
    """Each clearance term grows as its body (the robot, the object) nears an obstacle and
    only that one; the alignment term fades within the approach radius of the goal."""
    weights = dataclasses.replace(gym.make("mppi_gym/OmniPushBox-v0").unwrapped.task.weights,
                                  clearance=5.0, robot_clearance=3.0)
    env = gym.make("mppi_gym/OmniPushBox-v0", weights=weights)
    u = env.unwrapped
    task = u.task
    assert task.approach_radius > 0
    obstacle = task.obstacles[0]

    def terms(robot_xy, obj_xy):
        env.reset(seed=0)
        qpos, qvel = u.data.qpos.copy(), np.zeros(u.model.nv)
        qpos[u.model.joint("robot/x").qposadr[0]] = robot_xy[0]
        qpos[u.model.joint("robot/y").qposadr[0]] = robot_xy[1]
        adr = u.model.joint("object").qposadr[0]
        qpos[adr:adr + 2] = obj_xy
        u.set_state(qpos, qvel)
        return env.step(np.zeros(3))[4]

    goal = np.asarray(task.goal[:2])
    below = obstacle.pos[1] - obstacle.half[1] - task.robot_radius
    far = terms((obstacle.pos[0], below - 0.3), (-0.6, 0.0))
    near = terms((obstacle.pos[0], below - 0.03), (-0.6, 0.0))
    nearer = terms((obstacle.pos[0], below - 0.01), (-0.6, 0.0))
    assert far["cost_robot_clearance"] == 0.0
    assert 0.0 < near["cost_robot_clearance"] < nearer["cost_robot_clearance"]
    assert nearer["cost_robot_clearance"] == pytest.approx(
        task.weights.robot_clearance * (1 - 0.01 / task.clearance_margin), rel=0.1)
    assert near["cost_clearance"] == nearer["cost_clearance"] == 0.0  # the object is far
    # The object (a box: the circle around its footprint) 1 cm from the obstacle's side.
    obj_radius = float(np.hypot(*task.obj_size[:2]))
    x_side = obstacle.pos[0] - obstacle.half[0] - obj_radius - 0.01
    box_near = terms((x_side - 0.8, obstacle.pos[1]), (x_side, obstacle.pos[1]))
    assert box_near["cost_clearance"] == pytest.approx(
        task.weights.clearance * (1 - 0.01 / task.clearance_margin), rel=0.1)
    assert box_near["cost_robot_clearance"] == 0.0
    # Robot beside the object, perpendicular to the goal direction: cos(alpha) = 0.
    r = task.approach_radius
    side = terms(goal + np.array([0.5, 2 * r]), goal + np.array([0.0, 2 * r]))
    assert side["cost_push_align"] == pytest.approx(task.weights.push_align, rel=0.05)
    half = terms(goal + np.array([0.5, r / 2]), goal + np.array([0.0, r / 2]))
    assert half["cost_push_align"] == pytest.approx(task.weights.push_align / 2, rel=0.1)
    env.close()


def test_goal_term_needs_position_and_yaw_within_the_tolerance():
    """The goal term costs w_g per step unless the box is within 0.9 x the position *and* the
    yaw tolerance (modulo a quarter turn); a task whose success is a region refuses it."""
    env = gym.make("mppi_gym/OmniPushBox-v0")
    u = env.unwrapped
    task = u.task
    w = task.weights.outside_goal
    assert w > 0

    def term(offset, dyaw):
        env.reset(seed=0)
        qpos, qvel = u.data.qpos.copy(), np.zeros(u.model.nv)
        adr = u.model.joint("object").qposadr[0]
        qpos[adr:adr + 2] = task.goal[:2] + np.asarray(offset)
        yaw = task.goal[2] + dyaw
        qpos[adr + 3:adr + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        u.set_state(qpos, qvel)
        return env.step(np.zeros(3))[4]["cost_outside_goal"]

    tol, yaw_tol = task.position_tol, task.yaw_tol
    assert term((0.0, 0.0), 0.0) == 0.0
    assert term((0.0, 0.8 * tol), 0.8 * yaw_tol) == 0.0
    assert term((0.95 * tol, 0.0), 0.0) == pytest.approx(w)  # a success, but not the margin
    assert term((0.0, 0.0), 0.95 * yaw_tol) == pytest.approx(w)
    assert term((0.0, 0.0), math.pi / 2) == 0.0  # a square after a quarter turn
    assert term((2 * tol, 0.0), 0.0) == pytest.approx(w)
    sphere = gym.make("mppi_gym/OmniPushSphere-v0").unwrapped.task
    with pytest.raises(ValueError, match="outside_goal must be 0"):
        gym.make("mppi_gym/OmniPushSphere-v0",
                 weights=dataclasses.replace(sphere.weights, outside_goal=1.0))
    env.close()


def test_obstacle_contact_fails_the_box_task():
    env = gym.make("mppi_gym/OmniPushBox-v0")
    u = env.unwrapped
    env.reset(seed=0)
    obstacle = u.task.obstacles[0]
    qpos = u.data.qpos.copy()
    # The robot's footprint (0.25 m half width) pressed 1 cm into obstacle0's lower face.
    qpos[u.model.joint("robot/x").qposadr[0]] = obstacle.pos[0]
    qpos[u.model.joint("robot/y").qposadr[0]] = obstacle.pos[1] - obstacle.half[1] - 0.24
    u.set_state(qpos, np.zeros(u.model.nv))
    info = env.step(np.zeros(3))[4]
    assert info["contact_count"] == 1 and info["cost_collision"] > 0
    env.close()


def test_world_draws_its_object():
    env = gym.make("mppi_gym/OmniPushBox-v0")
    masses, sizes = set(), set()
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        model = env.unwrapped.model
        masses.add(round(float(model.body("object").mass[0]), 6))
        sizes.add(round(float(model.geom("object").size[0]), 6))
        # The box rests on the floor whatever its drawn size.
        assert obs[2] == pytest.approx(model.geom("object").size[2])
    assert len(masses) == 4 and all(1.4 <= m <= 2.6 for m in masses)
    assert len(sizes) == 4 and all(abs(s - 0.15) < 0.03 for s in sizes)
    env.close()


def _floor_and_robot() -> tuple[mujoco.MjModel, mujoco.MjData]:
    scene = mujoco.MjSpec.from_string(
        f'<mujoco><worldbody><geom name="floor" type="plane" size="5 5 0.1" '
        f'contype="{COLLISION["floor"][0]}" conaffinity="{COLLISION["floor"][1]}"/>'
        '</worldbody></mujoco>')
    attach_robot(scene, diff_drive_spec(), prefix="robot/")
    model = scene.compile()
    return model, mujoco.MjData(model)


def test_diff_drive_moves_through_its_wheels():
    """(v, omega) drives the wheels; the chassis follows through friction, never sideways."""
    model, data = _floor_and_robot()
    data.ctrl[:] = (0.5, 0.0)
    mujoco.mj_step(model, data, 100)  # 2 s
    assert data.qpos[0] == pytest.approx(0.5 * 2.0, abs=0.15) and abs(data.qpos[1]) < 1e-3
    assert data.qvel[0] == pytest.approx(0.5, abs=0.02)
    # Driving and turning: the chassis' velocity stays along its heading (no side slip).
    data.ctrl[:] = (0.5, 1.0)
    for _ in range(50):
        mujoco.mj_step(model, data)
        heading = data.xmat[model.body("robot/chassis").id].reshape(3, 3)[:2, 0]
        side = abs(heading[0] * data.qvel[1] - heading[1] * data.qvel[0])
        assert side < 0.05
    assert data.qvel[5] == pytest.approx(1.0, abs=0.1)
    # Without floor friction under the wheels the same command goes nowhere.
    model.geom_friction[model.geom("robot/left_wheel").id, 0] = 0.0
    model.geom_friction[model.geom("robot/right_wheel").id, 0] = 0.0
    model.geom_friction[model.geom("floor").id, 0] = 0.0
    mujoco.mj_resetData(model, data)
    data.ctrl[:] = (0.5, 0.0)
    mujoco.mj_step(model, data, 50)
    assert abs(data.qpos[0]) < 0.01


@pytest.mark.parametrize("timestep", [0.02, 0.04])  # the world's and the planner's step
def test_diff_drive_stays_stable_under_random_commands(timestep):
    """Random (v, omega) commands, held 0.08 s, for 144 steps, on 32 robots: none blows up.

    The servos act on tendons spanning both wheels, whose damping MuJoCo 4.2 integrates
    explicitly: without the wheels' armature (DiffDriveDims.wheel_armature) a wheel that lifts
    off spins up and the state reaches 1e8 (about half of these rollouts at 0.04 s)."""
    from mujoco import rollout

    model, data = _floor_and_robot()
    model.opt.timestep = timestep
    mujoco.mj_forward(model, data)
    k, steps = 32, round(144 * 0.04 / timestep)
    rng = np.random.default_rng(7)
    hold = round(0.08 / timestep)
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    controls = np.repeat(rng.uniform(low, high, size=(k, steps // hold, model.nu)), hold, axis=1)
    start = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, start, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state, _ = rollout.rollout(model, data, np.tile(start, (k, 1)), controls)
    wheels = model.jnt_dofadr[model.joint("robot/left").id] + np.arange(2)
    qvel = state[:, :, 1 + model.nq + wheels]  # FULLPHYSICS: time, qpos, qvel, ...
    assert np.isfinite(state).all()
    # Commands ask at most 1 m/s and 2 rad/s: wheel speeds of about 20 rad/s.
    assert np.abs(qvel).max() < 40.0, np.abs(qvel).max()


@pytest.mark.parametrize(("env_id", "samples"), [("mppi_gym/OmniPushBox-v0", 128),
                                                 ("mppi_gym/OmniPushSphere-v0", 128),
                                                 ("mppi_gym/DiffDrivePushBox-v0", 128)])
def test_mppi_makes_progress(env_id, samples):
    """50 control steps (2 s) with fewer samples than the default: the object nears the goal."""
    from mppi_gym.agents import MPPIAgent

    env = gym.make(env_id)
    task = env.unwrapped.task
    agent = MPPIAgent(task, dataclasses.replace(task.mppi, num_samples=samples),
                      engine="mujoco")
    obs, _ = env.reset(seed=0)
    agent.reset()
    first = None
    for _ in range(50):
        obs, _, terminated, truncated, info = env.step(agent.act(obs))
        first = info["position_error"] if first is None else first
        if terminated or truncated:
            break
    agent.close()
    env.close()
    assert info["position_error"] < first - 0.3, info
    assert not info["unstable"]
