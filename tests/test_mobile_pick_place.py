"""MobilePickPlace: the 12-DOF model, Gymnasium conformance, bad options, the success metric
(cube at the goal, released, at rest) on states set by hand, and a short MPPI run."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from mppi_gym.robots import mobile_manipulator_spec
from mppi_gym.robots.mobile_manipulator import MOBILE_MANIPULATOR_JOINTS
from mppi_gym.tasks.mobile_pick_place import GOAL, TABLE_HEIGHT, TABLES, check_goal

ENV_ID = "mppi_gym/MobilePickPlace-v0"


def test_robot_has_12_dof_and_11_controls():
    model = mobile_manipulator_spec().compile()
    assert model.nq == model.nv == 12 and model.nu == 11
    assert [model.joint(i).name for i in range(model.njnt)] == list(MOBILE_MANIPULATOR_JOINTS)
    ranges = {model.actuator(i).name: tuple(model.actuator_ctrlrange[i])
              for i in range(model.nu)}
    assert ranges["vx"] == ranges["vy"] == (-1.0, 1.0) and ranges["wz"] == (-1.5, 1.5)
    for i in range(1, 8):
        limit = 87.0 if i <= 4 else 12.0
        assert ranges[f"panda/actuator{i}"] == (-limit, limit)  # torque motors [N m]
    assert ranges["panda/gripper/fingers"] == (-70.0, 70.0)
    # Torque motors, not servos: no velocity feedback in the actuator.
    arm = model.actuator("panda/actuator1").id
    assert model.actuator_biastype[arm] == mujoco.mjtBias.mjBIAS_NONE
    # The coupled fingers: one actuator, the equality keeps them together.
    data = mujoco.MjData(model)
    data.ctrl[-1] = 30.0  # open
    mujoco.mj_step(model, data, 25)
    left = data.joint("panda/gripper/finger_left").qpos[0]
    right = data.joint("panda/gripper/finger_right").qpos[0]
    assert left > 0.03 and abs(left - right) < 1e-3


def test_zero_command_holds_the_arm():
    """Gravity compensation: with no torque the arm stays where it is."""
    model = mobile_manipulator_spec().compile()
    data = mujoco.MjData(model)
    home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    data.qpos[3:10] = home
    mujoco.mj_step(model, data, 50)
    assert np.abs(data.qpos[3:10] - home).max() < 1e-3


def test_bad_builder_arguments_raise():
    with pytest.raises(ValueError, match="arm_damping must be 7 non-negative"):
        mobile_manipulator_spec(arm_damping=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"arm_offset must be \(x, y\) on the base's top"):
        mobile_manipulator_spec(arm_offset=(0.5, 0.0))


def test_cube_rests_on_the_table_at_reset():
    env = gym.make(ENV_ID)
    u = env.unwrapped
    (x, y), (hx, hy) = TABLES["table0"]
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        half = u.model.geom("cube").size[2]
        assert obs[2] == pytest.approx(TABLE_HEIGHT + half)
        assert abs(obs[0] - x) < hx and abs(obs[1] - y) < hy
        for _ in range(10):
            obs, *_, info = env.step(np.zeros(11))
        # It stays there (the robot at rest touches nothing).
        assert obs[2] == pytest.approx(TABLE_HEIGHT + half, abs=2e-3)
        assert info["cube_speed"] < 0.01 and info["released"] and not info["is_success"]
        assert info["table_contact_count"] == 0
    env.close()


@pytest.mark.parametrize(("goal", "message"), [
    ((0.0, 1.15), "goal must be 3 finite numbers"),
    ((0.0, 1.15, float("nan")), "goal must be 3 finite numbers"),
    ((5.0, 0.0, 0.025), r"goal \[5.0, 0.0, 0.025\] is unreachable: it must lie within"),
    ((0.0, 1.15, 0.9), r"goal \[0.0, 1.15, 0.9\] is over table1.*in the air or inside"),
    ((0.0, 1.15, 0.2), r"goal \[0.0, 1.15, 0.2\] is over table1"),
    ((1.26, 0.0, 0.025), r"goal \[1.26, 0.0, 0.025\] is unreachable: a cube there would overlap"),
    ((-1.0, -1.0, 0.5), r"goal \[-1.0, -1.0, 0.5\] is off every table"),
])
def test_bad_goal_raises(goal, message):
    with pytest.raises(ValueError, match=message):
        gym.make(ENV_ID, goal=goal)


def test_goals_a_cube_can_rest_at_are_accepted():
    assert np.allclose(check_goal(GOAL), GOAL)
    check_goal((-1.0, -1.0, 0.025))  # on the floor
    check_goal((1.0, 0.2, TABLE_HEIGHT + 0.025))  # elsewhere on table 0


def _set(env, cube_pos, fingers: float, cube_vel=(0.0, 0.0, 0.0), hand_at_cube=False,
         force: float = 0.0):
    """Put the cube at ``cube_pos`` (moving at ``cube_vel``) and the fingers at ``fingers`` m
    each; with ``hand_at_cube`` the base is moved so the hand's pads straddle the cube. Returns
    the info of one step with hand force ``force`` (the base keeps still, the arm holds)."""
    u = env.unwrapped
    m, d = u.model, u.data
    qpos, qvel = d.qpos.copy(), np.zeros(m.nv)
    for name in ("finger_left", "finger_right"):
        qpos[m.joint(f"robot/panda/gripper/{name}").qposadr[0]] = fingers
    adr = m.joint("cube").qposadr[0]
    if hand_at_cube:
        mujoco.mj_forward(m, d)
        tcp = d.site("robot/panda/ee").xpos.copy()
        for i, axis in enumerate(("x", "y")):
            qpos[m.joint(f"robot/{axis}").qposadr[0]] += cube_pos[i] - tcp[i]
        qpos[adr + 2] = tcp[2]
    else:
        qpos[adr + 2] = cube_pos[2]
    qpos[adr:adr + 2] = cube_pos[:2]
    qpos[adr + 3:adr + 7] = (1.0, 0.0, 0.0, 0.0)
    qvel[m.joint("cube").dofadr[0]:m.joint("cube").dofadr[0] + 3] = cube_vel
    u.set_state(qpos, qvel)
    return env.step(np.r_[np.zeros(10), force])[4]


def test_success_needs_cube_at_goal_released_and_at_rest():
    env = gym.make(ENV_ID)
    u = env.unwrapped
    obs, _ = env.reset(seed=0)
    goal = u.task.split_obs(obs).goal
    half = float(u.model.geom("cube").size[2])
    rest = np.array([goal[0], goal[1], TABLE_HEIGHT + half])
    info = _set(env, rest, fingers=0.04)
    assert info["is_success"] and info["released"] and info["goal_distance"] < 0.01
    assert info["time_to_success"] > 0
    # 5 cm off the goal: no success.
    info = _set(env, rest + np.array([0.05, 0.0, 0.0]), fingers=0.04)
    assert not info["is_success"] and info["goal_distance"] == pytest.approx(0.05, abs=0.01)
    # At the goal but sliding at 0.3 m/s: not at rest.
    info = _set(env, rest, fingers=0.04, cube_vel=(0.3, 0.0, 0.0))
    assert not info["is_success"] and info["cube_speed"] > 0.05
    env.close()


def test_a_held_cube_is_not_released():
    """The hand closed on the cube at the goal: grasped, not released, so no success."""
    env = gym.make(ENV_ID, goal=(0.6, -0.3, 0.025))  # a floor goal (the arm's reach unused)
    u = env.unwrapped
    env.reset(seed=0)
    half = float(u.model.geom("cube").size[0])
    # The pads pressed 1 mm into the cube's faces, squeezing with 20 N.
    info = _set(env, (0.0, 0.0, 0.0), fingers=half - 0.001, hand_at_cube=True, force=-20.0)
    for _ in range(5):
        info = env.step(np.r_[np.zeros(10), -20.0])[4]
    assert info["grasped"] and not info["released"] and not info["is_success"]
    assert info["lifted"]  # held in the air, off every support
    # Opened, the hand lets it go: released (and falling, so still no success).
    for _ in range(3):
        info = env.step(np.r_[np.zeros(10), 70.0])[4]
    assert info["released"] and not info["grasped"] and not info["is_success"]
    env.close()


def test_mppi_reaches_for_the_cube():
    """25 control steps (1 s) with few samples: the hand nears the cube, the world stays sane."""
    from mppi_gym.agents import MPPIAgent

    env = gym.make(ENV_ID)
    task = env.unwrapped.task
    agent = MPPIAgent(task, dataclasses.replace(task.mppi, num_samples=64),
                      engine="mujoco")
    obs, _ = env.reset(seed=0)
    agent.reset()
    first = None
    for _ in range(25):
        obs, *_, info = env.step(agent.act(obs))
        first = info["cost_robot_to_object"] if first is None else first
    agent.close()
    env.close()
    assert info["cost_robot_to_object"] < 0.5 * first, info
    assert not info["unstable"] and info["table_contact_count"] == 0


def _hand_over_cost(task, offsets, width: float, held: bool) -> np.ndarray:
    """The planner's step cost of the cube resting on table 1 at ``goal + (d, 0, 0)`` for each
    d in ``offsets``, the hand pointing down and square to it, the arm at home, nothing moving:
    held (the hand's point at the cube's centre, the fingers ``width`` apart) or let go (the
    hand open, RETREAT above it)."""
    import jax.numpy as jnp

    from mppi_gym.engines.base import Trajectory
    from mppi_gym.robots import PANDA_HOME
    from mppi_gym.tasks.mobile_pick_place import GRIPPER_OPEN, RETREAT

    model = task.spec().compile()
    n = len(offsets)
    data = np.zeros((n, 1, model.nsensordata))
    qpos = np.zeros((n, 1, model.nq))
    for i, name in enumerate(MOBILE_MANIPULATOR_JOINTS[3:10]):
        qpos[:, 0, model.joint(f"robot/{name}").qposadr[0]] = PANDA_HOME[i]

    def put(sensor, value):
        data[:, 0, task.layout.slice(sensor)] = value

    cube = np.asarray(task.goal) + np.outer(offsets, [1.0, 0.0, 0.0])
    put("object_pos", cube)
    put("ee_pos", cube if held else cube + np.array([0.0, 0.0, RETREAT]))
    put("ee_xaxis", [1.0, 0.0, 0.0])
    put("object_xaxis", [1.0, 0.0, 0.0])
    put("ee_zaxis", [0.0, 0.0, -1.0])
    put("gripper_width", width if held else GRIPPER_OPEN)
    traj = Trajectory(jnp.asarray(qpos), jnp.zeros((n, 1, model.nv)), jnp.asarray(data),
                      task.layout)
    return np.asarray(task.total_cost(traj, jnp.zeros((n, 1, model.nu)),
                                      jnp.asarray(task.goal)))[:, 0]


@pytest.mark.parametrize("width", [0.035, 0.05])  # a cube 1.5 sigma small, the nominal one
def test_a_held_cube_is_drawn_in_and_let_go_at_the_goal(width):
    """The hand-over from holding to letting go has no barrier: carried in on the table from
    6 cm to 1 cm the held cube's cost falls at every millimetre (with the bonus too small for
    the pay for holding it gave up, the cube was held 3.7-5 cm short for the rest of the
    episode), and from 2 cm on, letting it go costs less than holding it; 10 cm out, holding
    it costs less than letting it go."""
    from mppi_gym.tasks.mobile_pick_place import POSITION_TOL, MobilePickPlaceTask

    task = MobilePickPlaceTask()  # the registered id's defaults
    offsets = np.arange(0.06, 0.0095, -0.001)
    held = _hand_over_cost(task, offsets, width, held=True)
    assert np.all(np.diff(held) < 0), dict(zip(offsets.round(3), held.round(3), strict=True))
    inside = offsets[offsets <= POSITION_TOL - 0.01]
    released = _hand_over_cost(task, inside, width, held=False)
    assert np.all(released < held[offsets <= POSITION_TOL - 0.01])
    far = _hand_over_cost(task, [0.1], width, held=True)
    assert far < _hand_over_cost(task, [0.1], width, held=False)


def test_warp_copy_holds_a_grasp_in_its_buffers():
    """The warp planner copy's own settings (a fixed 5 solver iterations, a 96-contact pool and
    400 rows per world, far under the bound from every geom pair) reach the engine, and its
    rollouts from a grasp on the table (pads, fingers, hand and table all on the cube) fit
    them: an overflow would raise."""
    pytest.importorskip("mujoco_warp")
    from mppi_gym.agents import MPPIAgent

    env = gym.make(ENV_ID)
    task = env.unwrapped.task
    obs, _ = env.reset(seed=0)
    cube = env.unwrapped.data.body("cube").xpos.copy()
    _set(env, cube, fingers=float(env.unwrapped.model.geom("cube").size[0]) - 0.001,
         hand_at_cube=True, force=-20.0)
    obs, *_, info = env.step(np.r_[np.zeros(10), -20.0])
    agent = MPPIAgent(task, dataclasses.replace(task.mppi, num_samples=16, eta_max=8.0),
                      engine="warp", settings=dataclasses.replace(task.planner.warp, device="cpu"))
    engine = agent.engine
    agent.reset()
    for _ in range(2):
        agent.act(obs)
    agent.close()
    env.close()
    assert info["grasped"]
    assert engine.settings.iterations == 5 and engine.settings.graph_conditional is False
    assert (engine.nconmax, engine.njmax) == (96, 400)
    usage = engine.usage
    assert usage is not None and usage.contacts > 4 * agent.config.num_samples  # the grasps
    assert usage.constraint_rows <= engine.njmax and usage.contacts <= engine.naconmax
