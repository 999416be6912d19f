"""RL baselines that learn (issue 14): the shaped reward option, SAC / TQC / PPO training behind
VecNormalize, checkpoints that carry their id and statistics, all through the one loop."""

from __future__ import annotations

import dataclasses
import json
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from mppi_gym.agents.baselines import (
    SB3Policy,
    algorithm,
    save_checkpoint,
    stats_path,
)
from mppi_gym.agents.sb3_features import feature_map
from mppi_gym.agents.sb3_training import ZOO_ENTRIES, train, zoo_entry
from mppi_gym.envs import TASKS
from mppi_gym.evaluate.loading import load_agent, parse_agent_spec
from mppi_gym.evaluation import run_episode
from mppi_gym.tasks.panda_reach import EE_SITE
from mppi_gym.tasks.pick_place_scene import CUBE_HALF
from mppi_gym.tasks.point_nav import ROBOT_RADIUS
from mppi_gym.tasks.rewards import (
    GoalReward,
    GoalRewardWeights,
    PushRewardWeights,
    goal_reward_terms,
)

NAV = "mppi_gym/PointNav-v0"
REACH = "mppi_gym/PandaReach-v0"
PUSH = "mppi_gym/PandaPush-v0"
BOX, BALL, DIFF = ("mppi_gym/OmniPushBox-v0", "mppi_gym/OmniPushSphere-v0",
                   "mppi_gym/DiffDrivePushBox-v0")
PICK = "mppi_gym/MobilePickPlace-v0"
SHAPED = [NAV, REACH, PUSH, BOX, BALL, DIFF, PICK]
CASES = [(s.id, "cost") for s in TASKS] + [(i, "shaped") for i in SHAPED]


@pytest.mark.parametrize(("env_id", "reward"), CASES)
def test_sb3_check_env_passes(env_id, reward):
    env = gym.make(env_id, reward=reward)
    assert env.unwrapped.task.rewards == (("cost", "shaped") if env_id in SHAPED else ("cost",))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "We recommend you to use a symmetric")  # SAC rescales
        check_env(env, warn=True)
    env.close()


def test_reward_option_is_checked():
    with pytest.raises(ValueError, match="PointNavTask has no reward 'dense'; its rewards: "
                                         "'cost', 'shaped'"):
        gym.make(NAV, reward="dense")
    with pytest.raises(ValueError, match="PandaPushObjectsTask has no reward 'shaped'"):
        gym.make("mppi_gym/PandaPushObjects-v0", reward="shaped")
    with pytest.raises(ValueError, match="reward_weights apply to reward='shaped'"):
        gym.make(NAV, reward_weights=GoalRewardWeights())
    with pytest.raises(TypeError, match="reward_weights must be GoalRewardWeights, got dict"):
        gym.make(NAV, reward="shaped", reward_weights={"progress": 1.0})
    with pytest.raises(ValueError, match=r"gamma must be in \(0, 1\], got 0"):
        GoalRewardWeights(gamma=0)
    with pytest.raises(ValueError, match="contact must be a finite number >= 0"):
        GoalRewardWeights(contact=-1.0)


def test_goal_reward_terms():
    w = GoalRewardWeights(progress=10.0, success=5.0, contact=2.0, effort=0.5, time=0.1,
                          gamma=0.9)
    toward = goal_reward_terms(1.0, 0.8, terminated=False, success=False, contact=False,
                               effort=0.25, weights=w)
    assert toward == pytest.approx({"progress": 10 * (0.9 * -0.8 + 1.0), "success": 0.0,
                                    "contact": 0.0, "clearance": 0.0, "effort": -0.125,
                                    "time": -0.1})
    away = goal_reward_terms(1.0, 1.2, terminated=False, success=False, contact=True,
                             effort=0.0, weights=w)
    assert away["progress"] < 0 and away["contact"] == -2.0
    # The terminal state's potential is 0: the last step earns the whole remaining distance.
    done = goal_reward_terms(0.12, 0.05, terminated=True, success=True, contact=False,
                             effort=0.0, weights=w)
    assert done == pytest.approx({"progress": 1.2, "success": 5.0, "contact": 0.0,
                                  "clearance": 0.0, "effort": 0.0, "time": -0.1})
    # Goal reached after a contact: terminal, but no bonus.
    denied = goal_reward_terms(0.12, 0.05, terminated=True, success=False, contact=False,
                               effort=0.0, weights=w)
    assert denied["success"] == 0.0


def test_the_clearance_term_grows_from_the_margin_inward():
    w = GoalRewardWeights(clearance=2.0, clearance_margin=0.05)

    def term(d):
        return goal_reward_terms(1.0, 1.0, terminated=False, success=False, contact=False,
                                 effort=0.0, weights=w, clearance=d)["clearance"]

    assert term(0.2) == 0.0 and term(0.05) == 0.0 and term(np.inf) == 0.0
    assert term(0.02) == pytest.approx(-2.0 * 0.6) and term(0.0) == pytest.approx(-2.0)
    assert term(-0.01) == pytest.approx(-2.0 * 1.2)  # inside the obstacle: more
    assert goal_reward_terms(1.0, 1.0, terminated=False, success=False, contact=False,
                             effort=0.0, weights=GoalRewardWeights(),
                             clearance=0.0)["clearance"] == 0.0  # off by default


def test_panda_reach_pays_the_clearance_term_from_the_arms_distance():
    far = GoalRewardWeights(progress=20.0, clearance=1.0, clearance_margin=10.0)
    env = gym.make(REACH, reward="shaped", reward_weights=far)
    env.reset(seed=3)
    model, data = env.unwrapped.model, env.unwrapped.data
    distance = env.unwrapped.task.clearance(model, distmax=10.0)
    for _ in range(3):
        _, _, _, _, info = env.step(env.action_space.sample() * 0.2)
        # A 10 m margin: every step pays -(1 - d / 10) for the arm's distance d after it.
        assert info["reward_clearance"] == pytest.approx(-(1.0 - distance(data) / 10.0))
        assert -1.0 < info["reward_clearance"] < -0.9
    with pytest.raises(ValueError, match=r"clearance weight 1\.0 given, but this task's shaped "
                                         "reward has no obstacle distance"):
        GoalReward(far, 1.0, np.ones(2))
    env.close()


def test_point_nav_pays_the_clearance_term_from_the_robots_gap_to_the_obstacles():
    w = GoalRewardWeights(progress=10.0, clearance=2.0, clearance_margin=10.0)
    env = gym.make(NAV, reward="shaped", reward_weights=w)
    obs, _ = env.reset(seed=5)
    obstacles = obs[-15:].reshape(5, 3)  # x, y, radius of each obstacle
    for _ in range(3):
        obs, _, _, _, info = env.step(env.action_space.sample())
        gap = (np.linalg.norm(obstacles[:, :2] - obs[:2], axis=1) - obstacles[:, 2]
               - ROBOT_RADIUS).min()
        # A 10 m margin keeps every course inside it: each step pays -2 (1 - gap / 10).
        assert info["reward_clearance"] == pytest.approx(-2.0 * (1.0 - gap / 10.0))
        assert -2.0 < info["reward_clearance"] < -1.5
    env.close()


def _restart_at(env, qpos, goal, qvel=None):
    """Put the world at ``qpos`` (at rest, or moving with ``qvel``) and restart metrics and
    reward from there."""
    world = env.unwrapped
    qvel = np.zeros(world.model.nv) if qvel is None else np.asarray(qvel, dtype=float)
    world.set_state(np.asarray(qpos, dtype=float), qvel)
    return world.set_goal(goal)


def _shaped(info):
    return {k[len("reward_"):]: v for k, v in info.items() if k.startswith("reward_")}


def test_point_nav_shaped_reward_from_hand_set_states():
    env = gym.make(NAV, reward="shaped")
    world = env.unwrapped
    w = world.reward_weights
    assert w == world.task.default_reward_weights and w.gamma == 0.99
    obs, _ = env.reset(seed=0)
    goal = obs[6:8]
    unit = goal / np.linalg.norm(goal)
    # Half-way, at rest, no obstacle near the line for seed 0's first steps: drive toward it.
    start = goal - 1.0 * unit + np.array([-unit[1], unit[0]]) * 1.5
    _restart_at(env, [*start, 0.0], goal)
    direction = (goal - start) / np.linalg.norm(goal - start)
    _, reward, terminated, _, info = env.step(np.array([*(1.5 * direction), 0.0]))
    d0, d1 = np.linalg.norm(goal - start), info["goal_distance"]
    terms = _shaped(info)
    assert d1 < d0 and not terminated
    assert terms["progress"] == pytest.approx(w.progress * (d0 - w.gamma * d1)) and \
        terms["progress"] > 0
    assert terms["success"] == 0 and terms["contact"] == 0 and terms["time"] == -w.time
    assert terms["effort"] == pytest.approx(-w.effort * np.mean((np.r_[1.5 * direction, 0] / 1.5)
                                                                ** 2))
    assert reward == pytest.approx(sum(terms.values()))
    assert info["cost_goal"] > 0  # the planner's terms are still reported
    # Driving away: negative progress.
    _, _, _, _, info = env.step(np.array([*(-1.5 * direction), 0.0]))
    assert _shaped(info)["progress"] < 0
    # 0.12 m short of the goal, stepping in: success, the bonus, phi(goal) = 0.
    _restart_at(env, [*(goal - 0.12 * unit), 0.0], goal)
    _, _, terminated, _, info = env.step(np.array([*(1.5 * unit), 0.0]))
    terms = _shaped(info)
    assert terminated and info["is_success"]
    assert terms["success"] == w.success and terms["progress"] == pytest.approx(w.progress * 0.12)
    # Against an obstacle: the contact penalty on that step.
    x, y, r = obs[8:11]
    centre = np.array([x, y])
    side = -centre / np.linalg.norm(centre)  # the obstacle's side facing the start
    _restart_at(env, [*(centre + side * (r + 0.15 - 0.01)), 0.0], goal)
    _, _, _, _, info = env.step(np.array([*(-side), 0.0]))
    assert info["contact_count"] == 1 and _shaped(info)["contact"] == -w.contact
    env.close()


def test_panda_reach_shaped_reward_from_hand_set_states():
    env = gym.make(REACH, reward="shaped")
    world = env.unwrapped
    w = world.reward_weights
    env.reset(seed=1)
    model, data = world.model, world.data
    ee = model.site(EE_SITE).id
    jac = np.zeros((3, model.nv))
    for sign in (1.0, -1.0):
        # The goal 0.1 m away along y, the flange commanded at 0.3 m/s toward it or away.
        world.set_state(data.qpos.copy(), np.zeros(7))  # at rest; site poses of this qpos
        here = data.site_xpos[ee].copy()
        world.set_goal(here + np.array([0.0, 0.1, 0.0]))
        mujoco.mj_jacSite(model, data, jac, None, ee)
        qdot = np.linalg.pinv(jac[:, :7]) @ np.array([0.0, sign * 0.3, 0.0])
        _, _, _, _, info = env.step(np.clip(qdot, -2.0, 2.0))
        progress = _shaped(info)["progress"]
        assert (progress > 0) if sign > 0 else (progress < 0)
        assert progress == pytest.approx(w.progress * (0.1 - w.gamma * info["goal_distance"]))
    # The goal 3 cm from the flange: reached on the first step, the bonus.
    world.set_state(data.qpos.copy(), np.zeros(7))
    world.set_goal(data.site_xpos[ee] + np.array([0.03, 0.0, 0.0]))
    _, _, terminated, _, info = env.step(np.zeros(7))
    assert terminated and info["is_success"] and _shaped(info)["success"] == w.success
    env.close()


def _push_distances(model, data, goal):
    """The push reward's distances from ``data``'s poses, which every metric reads (after
    mj_step, those of the last physics step's start)."""
    d = data
    tip, block = d.site("panda/ee").xpos, d.body("object").xpos
    rel, to_goal = tip[:2] - block[:2], goal[:2] - block[:2]
    cos = rel @ to_goal / (np.linalg.norm(rel) * np.linalg.norm(to_goal) + 1e-6)
    x = d.body("object").xmat.reshape(3, 3)[:, 0]
    yaw = (np.arctan2(x[1], x[0]) - goal[2] + np.pi) % (2 * np.pi) - np.pi
    return {"approach": np.linalg.norm(tip - block), "align": cos + 1.0,
            "push": np.linalg.norm(to_goal), "yaw": abs(yaw), "height": abs(tip[2] - 0.025)}


def test_panda_push_shaped_reward_telescopes_and_pays_success():
    w = PushRewardWeights(gamma=1.0)
    env = gym.make(PUSH, reward="shaped", reward_weights=w)
    world = env.unwrapped
    obs, _ = env.reset(seed=4)
    goal = obs[-3:]
    start = _push_distances(world.model, world.data, goal)
    sums: dict = {}
    rng = np.random.default_rng(0)
    for _ in range(25):  # the arm sweeps about; the block may or may not move
        _, reward, terminated, _, info = env.step(rng.uniform(-1.0, 1.0, 7))
        terms = _shaped(info)
        assert reward == pytest.approx(sum(terms.values())) and not terminated
        for k, v in terms.items():
            sums[k] = sums.get(k, 0.0) + v
    end = _push_distances(world.model, world.data, goal)
    for name, weight in [("approach", 5.0), ("align", 1.0), ("push", 20.0), ("yaw", 1.0),
                         ("height", 5.0)]:
        # gamma = 1: each potential's progress sums to its weight times the distance gained.
        assert sums[name] == pytest.approx(weight * (start[name] - end[name]), abs=1e-9), name
    assert sums["success"] == 0 and sums["effort"] < 0
    assert sums["approach"] != 0 and sums["height"] != 0  # the sweep did move the tip
    # The block set on the goal at rest: success on the next step, the bonus, phi = 0.
    qpos = world.data.qpos.copy()
    qpos[:3] = [goal[0], goal[1], 0.025]
    qpos[3:7] = [np.cos(goal[2] / 2), 0.0, 0.0, np.sin(goal[2] / 2)]
    world.set_state(qpos, np.zeros(world.model.nv))
    for _ in range(10):  # a few steps for it to settle below the task's speed
        before = _push_distances(world.model, world.data, goal)
        _, _, terminated, _, info = env.step(np.zeros(7))
        terms = _shaped(info)
        if terminated:
            break
        assert terms["success"] == 0
    assert terminated and info["is_success"] and terms["success"] == w.success
    assert terms["push"] == pytest.approx(w.push * before["push"], abs=1e-9)
    assert terms["approach"] == pytest.approx(w.approach * before["approach"], abs=1e-9)
    with pytest.raises(TypeError, match="reward_weights must be PushRewardWeights"):
        gym.make(PUSH, reward="shaped", reward_weights=GoalRewardWeights())
    with pytest.raises(ValueError, match=r"PushRewardWeights\.push must be a finite number"):
        PushRewardWeights(push=-1.0)
    env.close()


def _mobile_distances(data, goal):
    """What the mobile push reward measures, written out from the world's poses."""
    robot, obj = data.site("robot/center").xpos[:2], data.body("object").xpos[:2]
    x = data.body("object").xmat.reshape(3, 3)[:, 0]
    cos = (robot - obj) @ (goal[:2] - obj) / (np.linalg.norm(robot - obj)
                                              * np.linalg.norm(goal[:2] - obj) + 1e-6)
    quarter = np.pi / 2  # the box is square: its yaw error is modulo a quarter turn
    yaw = (np.arctan2(x[1], x[0]) - goal[2] + quarter / 2) % quarter - quarter / 2
    return {"approach": np.linalg.norm(robot - obj), "align": cos + 1.0,
            "push": np.linalg.norm(goal[:2] - obj), "yaw": abs(yaw)}


def _assert_potentials_telescope(env, weights, distances, actions):
    """Step ``env`` (shaped, gamma 1) through ``actions``: every reward is the sum of its terms,
    no step ends the episode, and each potential's sum is its weight times the progress of
    its distance (``distances(data)``) from first to last state. The terms' sums."""
    data = env.unwrapped.data
    start, sums = distances(data), {}
    for action in actions:
        _, reward, terminated, _, info = env.step(action)
        terms = _shaped(info)
        assert reward == pytest.approx(sum(terms.values())) and not terminated
        for k, v in terms.items():
            sums[k] = sums.get(k, 0.0) + v
    end = distances(data)
    for name in start:
        assert sums[name] == pytest.approx(getattr(weights, name) * (start[name] - end[name]),
                                           abs=1e-6), name
    return sums


def _undiscounted_shaped(env_id, seed):
    """A world of ``env_id`` with its shaped reward at gamma 1 (so the potentials telescope),
    reset at ``seed``; returns it, the weights and the goal (the observation's last 3)."""
    default = gym.make(env_id, reward="shaped")
    w = dataclasses.replace(default.unwrapped.reward_weights, gamma=1.0)
    default.close()
    env = gym.make(env_id, reward="shaped", reward_weights=w)
    obs, _ = env.reset(seed=seed)
    return env, w, obs[-3:]


@pytest.mark.parametrize("env_id", [BOX, DIFF])
def test_mobile_push_shaped_reward_telescopes_and_pays_contact_and_success(env_id):
    env, w, goal = _undiscounted_shaped(env_id, seed=2)
    world = env.unwrapped
    rng = np.random.default_rng(1)
    # the robot wanders; it may or may not touch the box
    sums = _assert_potentials_telescope(env, w, lambda d: _mobile_distances(d, goal),
                                        [rng.uniform(-1.0, 1.0, world.task.nu)
                                         for _ in range(30)])
    assert sums["approach"] != 0 and sums["height"] == 0 and sums["contact"] == 0
    # The box (the world's draw of its size) pressed 2 mm into obstacle0's lower face and
    # moving into it, so that it still touches it at the state the step reaches: one contact
    # step, -w_contact.
    obstacle, box = world.task.obstacles[0], world.model.joint("object").qposadr[0]
    half = world.model.geom("object").size[1]
    qpos = world.data.qpos.copy()
    qpos[box:box + 2] = obstacle.pos[0], obstacle.pos[1] - obstacle.half[1] - half + 0.002
    qpos[box + 3:box + 7] = [1.0, 0.0, 0.0, 0.0]
    qvel = np.zeros(world.model.nv)
    qvel[world.model.joint("object").dofadr[0] + 1] = 0.5  # +y: into the obstacle
    _restart_at(env, qpos, goal, qvel)
    info = env.step(np.zeros(world.task.nu))[4]
    assert info["contact_count"] == 1 and _shaped(info)["contact"] == -w.contact == -1.0
    # The box on the goal at rest, the robot behind it: success, the bonus, phi = 0.
    qpos[box:box + 2], qpos[box + 3:box + 7] = goal[:2], [1.0, 0.0, 0.0, 0.0]
    _restart_at(env, qpos, goal)
    before = _mobile_distances(world.data, goal)
    _, _, terminated, _, info = env.step(np.zeros(world.task.nu))
    terms = _shaped(info)
    assert terminated and info["is_success"] and terms["success"] == w.success
    assert terms["push"] == pytest.approx(w.push * before["push"], abs=1e-6)
    env.close()


def _pick_distances(data, goal):
    ee, cube = data.sensor("ee_pos").data, data.sensor("object_pos").data
    return {"approach": np.linalg.norm(ee - cube), "push": np.linalg.norm(goal - cube),
            "height": abs(ee[2] - cube[2])}


def test_pick_place_shaped_reward_telescopes_and_pays_success():
    env, w, goal = _undiscounted_shaped(PICK, seed=3)
    world = env.unwrapped
    rng = np.random.default_rng(0)
    # the arm flails; the cube stays on its table
    sums = _assert_potentials_telescope(env, w, lambda d: _pick_distances(d, goal),
                                        [rng.uniform(world.task.ctrl_low, world.task.ctrl_high)
                                         * 0.3 for _ in range(15)])
    assert sums["approach"] != 0 and sums["align"] == sums["yaw"] == 0
    # The cube put down on the goal, the hand away from it: success once it has settled (a
    # step or two of contact), the bonus, phi = 0 on that step.
    cube = world.model.joint("cube").qposadr[0]
    qpos = world.data.qpos.copy()
    half = world.model.geom("cube").size[2]  # the world's draw of the cube's size
    qpos[cube:cube + 3] = goal[0], goal[1], goal[2] - CUBE_HALF + half
    qpos[cube + 3:cube + 7] = [1.0, 0.0, 0.0, 0.0]
    _restart_at(env, qpos, goal)
    for _ in range(5):
        before = _pick_distances(world.data, goal)
        _, _, terminated, _, info = env.step(np.zeros(world.task.nu))
        terms = _shaped(info)
        if terminated:
            break
        assert terms["success"] == 0
    assert terminated and info["is_success"] and terms["success"] == w.success
    assert terms["push"] == pytest.approx(w.push * before["push"], abs=1e-6)
    env.close()


def test_the_ball_is_not_charged_for_its_walls_or_its_yaw():
    env = gym.make(BALL, reward="shaped")
    w = env.unwrapped.reward_weights
    assert (w.contact, w.yaw) == (0.0, 0.0) and w.push > 0
    env.reset(seed=0)
    info = env.step(np.zeros(3))[4]
    assert "reward_contact" not in info and info["reward_yaw"] == 0.0
    with pytest.raises(ValueError, match=r"contact weight 1\.0 given, but this task's metrics "
                                         "count no obstacle contacts"):
        bad = gym.make(PUSH, reward="shaped", reward_weights=PushRewardWeights(contact=1.0))
        bad.reset(seed=0)
        bad.step(np.zeros(7))
    env.close()


@pytest.mark.parametrize("env_id", [BOX, DIFF])
def test_mobile_push_features_are_in_the_robots_frame(env_id):
    env = gym.make(env_id)
    world = env.unwrapped
    fmap = feature_map("mobile_push", world.task)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(15):  # moving and turned: a frame error would show
        obs = env.step(rng.uniform(-1.0, 1.0, world.task.nu))[0]
    f, data = fmap(obs), world.data
    mujoco.mj_forward(world.model, data)  # poses of the state observed (mj_step leaves the last
    assert f.shape == (fmap.dim,) == (22,)  # substep's start in xpos)
    robot, obj = data.site("robot/center").xpos[:2], data.body("object").xpos[:2]
    body = world.model.site_bodyid[world.model.site("robot/center").id]
    heading = np.arctan2(data.xmat[body][3], data.xmat[body][0])
    c, s = np.cos(heading), np.sin(heading)
    to_world = np.array([[c, -s], [s, c]])
    assert abs(heading) > 0.01
    np.testing.assert_allclose(to_world @ f[0:2], obj - robot, atol=1e-9)
    np.testing.assert_allclose(f[2], np.linalg.norm(obj - robot), atol=1e-9)
    np.testing.assert_allclose(to_world @ f[3:5], obs[-3:-1] - obj, atol=1e-9)
    # Velocities: the world's joint velocities (world-frame xy for the slide joints and for a
    # free joint's linear part) turned into the robot's frame; MuJoCo's body velocity is taken
    # at a point a few mm from the free joint's, hence 2 mm/s.
    m = world.model
    if env_id == BOX:
        robot_v = [obs[m.nq + m.joint(f"robot/{j}").dofadr[0]] for j in ("x", "y", "yaw")]
    else:
        adr = m.nq + m.joint("robot/chassis").dofadr[0]
        robot_v = [obs[adr], obs[adr + 1], obs[adr + 5]]  # local angular z: the floor is flat
    np.testing.assert_allclose(to_world @ f[8:10], robot_v[:2], atol=2e-3)
    np.testing.assert_allclose(f[10], robot_v[2], atol=1e-4)  # the chassis tilts a little
    adr = m.nq + m.joint("object").dofadr[0]
    np.testing.assert_allclose(to_world @ f[11:13], obs[adr:adr + 2], atol=2e-3)
    assert np.linalg.norm(robot_v[:2]) > 0.05  # it was moving
    table = f[14:].reshape(2, 4)
    assert table[0, 2] <= table[1, 2]  # nearest to the object first
    for row in table:
        centre = robot + to_world @ row[:2]
        ob = min(world.task.obstacles, key=lambda o: np.linalg.norm(centre - o.pos))
        np.testing.assert_allclose(centre, ob.pos, atol=1e-9)
        gap = np.abs(obj - ob.pos) - np.asarray(ob.half[:2])
        expected = (np.linalg.norm(np.maximum(gap, 0)) + min(gap.max(), 0)
                    - np.hypot(*world.task.obj_size[:2]))
        assert row[2] == pytest.approx(expected, abs=1e-9)
    with pytest.raises(ValueError, match=r"feature map 'mobile_push' is not one of "
                                         r"PandaPushTask's \(its maps: push\)"):
        feature_map("mobile_push", gym.make(PUSH).unwrapped.task)
    env.close()


def test_push_features_are_the_block_and_tip_relative_to_each_other():
    env = gym.make(PUSH)
    obs, _ = env.reset(seed=3)  # after a reset the world's poses are those of obs's qpos
    data = env.unwrapped.data
    f = feature_map("push", env.unwrapped.task)(obs)
    tip, block = data.site("panda/ee").xpos, data.body("object").xpos
    assert f.shape == (34,)
    np.testing.assert_allclose(f[:3], tip, atol=1e-9)
    np.testing.assert_allclose(f[3:6], tip - block, atol=1e-9)
    np.testing.assert_allclose(f[6:8], obs[-3:-1] - block[:2], atol=1e-9)
    np.testing.assert_allclose(f[11:14], data.site("panda/ee").xmat.reshape(3, 3)[:, 2],
                               atol=1e-9)
    np.testing.assert_allclose(f[14:21], obs[7:14])  # the arm's joints, not the block's
    with pytest.raises(ValueError, match=r"feature map 'push' is not one of PandaReachTask's "
                                         r"\(its maps: reach, reach_links\)"):
        feature_map("push", gym.make(REACH).unwrapped.task)
    env.close()


def test_feature_maps_are_the_observation_relative_to_the_robot():
    env = gym.make(NAV)
    obs, _ = env.reset(seed=2)
    task = env.unwrapped.task
    fmap = feature_map("point_nav", task)
    obs = obs.copy()
    obs[:2] = [0.5, -0.25]  # the robot somewhere else: everything moves with it
    obs[3:5] = [0.3, 0.4]
    f = fmap(obs)
    assert f.shape == (fmap.dim,) == (20,)
    goal = obs[6:8] - obs[:2]
    np.testing.assert_allclose(f[:5], [*goal, np.linalg.norm(goal), 0.3, 0.4])
    obstacles = obs[8:].reshape(5, 3)
    gaps = np.linalg.norm(obstacles[:, :2] - obs[:2], axis=1) - obstacles[:, 2]
    nearest = np.argmin(gaps)
    np.testing.assert_allclose(f[5:8], [*(obstacles[nearest, :2] - obs[:2]), gaps[nearest]])
    assert np.all(np.diff(f[5:].reshape(5, 3)[:, 2]) >= 0)  # nearest first
    np.testing.assert_allclose(fmap(np.stack([obs, obs])), np.stack([f, f]))
    with pytest.raises(ValueError, match=r"feature map 'reach' is not one of PointNavTask's "
                                         r"\(its maps: point_nav\)"):
        feature_map("reach", task)
    with pytest.raises(ValueError, match=r"takes observations \(23,\)"):
        fmap(np.zeros(5))
    env.close()
    reach = gym.make(REACH)
    obs, _ = reach.reset(seed=0)
    f = feature_map("reach", reach.unwrapped.task)(obs)
    hand = reach.unwrapped.data.site(EE_SITE).xpos  # the world's own forward kinematics
    np.testing.assert_allclose(f[14:17], obs[14:17] - hand, atol=1e-9)
    np.testing.assert_allclose(f[18:21], hand, atol=1e-9)
    reach.close()


def test_reach_links_sees_the_arms_gap_to_each_obstacle():
    """The arm's gaps are the world's own distances (the nearest is the clearance the metrics
    and the clearance reward use), nearest first, and follow the obstacles of each observation
    (one map serves every layout)."""
    reach = gym.make(REACH)
    fmap = feature_map("reach_links", reach.unwrapped.task)
    assert fmap.dim == 61
    for seed in (0, 3):
        obs, _ = reach.reset(seed=seed)
        world = reach.unwrapped
        f = fmap(obs)
        np.testing.assert_allclose(f[:21], feature_map("reach", world.task)(obs)[:21])
        table = f[21:].reshape(5, 8)
        assert np.all(np.diff(table[:, 4]) >= 0)  # nearest to the arm first
        clearance = type(world.task).clearance(world.model, distmax=2.0)(world.data)
        assert table[0, 4] == pytest.approx(clearance, abs=1e-9)
        obstacles = obs[17:].reshape(5, 4)
        hand = world.data.site(EE_SITE).xpos
        # Each row's obstacle: its centre - hand matches one of the observation's obstacles.
        for row in table:
            i = np.argmin(np.linalg.norm(obstacles[:, :3] - hand - row[:3], axis=1))
            np.testing.assert_allclose(row[:3], obstacles[i, :3] - hand, atol=1e-9)
            # The arm's nearest point lies gap + radius from the centre.
            assert np.linalg.norm(row[5:8]) == pytest.approx(row[4] + obstacles[i, 3], abs=1e-6)
            assert row[4] <= row[3] + 1e-9  # the hand is part of the arm
    reach.close()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Each algorithm trained a few hundred steps through :func:`train` (tiny buffers)."""
    runs = {}
    small = {"learning_starts": 100, "buffer_size": 2000, "batch_size": 64}
    for algo, over in (("SAC", small), ("TQC", small),
                       ("PPO", {"n_steps": 128, "batch_size": 64, "n_epochs": 2})):
        out = tmp_path_factory.mktemp(algo.lower())
        runs[algo] = train(NAV, algo, "shaped", 256, out, overrides=over, eval_every=128,
                           eval_episodes=1)
    runs["features"] = train(NAV, "SAC", "shaped", 256, tmp_path_factory.mktemp("features"),
                             overrides=small, eval_every=128, eval_episodes=1,
                             shaping_gamma=1.0, features="point_nav", n_envs=2)
    return runs


@pytest.mark.parametrize("algo", ["SAC", "TQC", "PPO"])
def test_training_writes_a_checkpoint_the_eval_loop_runs(trained, algo, tmp_path):
    run = trained[algo]
    assert run.algo == algo and run.entry == next(k for k, v in ZOO_ENTRIES.items()
                                                  if v is zoo_entry(algo))
    assert [p.steps for p in run.curve] == [128, 256]
    assert run.best_steps in (128, 256) and run.max_episode_steps == 250
    assert run.env_kwargs["reward_weights"].gamma == run.hyperparameters.get("gamma", 0.99)
    record = run.record()
    json.dumps(record)  # JSON-able as it is
    assert record["wall_s"] >= record["eval_wall_s"] > 0 and record["cpu_s"] > 0
    env = gym.make(NAV, max_episode_steps=15)
    loaded = load_agent(parse_agent_spec(f"sb3:{run.best_path}"), env)
    assert loaded.settings["algorithm"] == algo and loaded.settings["trained_on"] == NAV
    assert loaded.settings["trained_reward"] == "shaped" and loaded.settings["vecnormalize"]
    result = run_episode(env, loaded.policy, seed=0)
    assert result.steps == 15 and "contact_count" in result.metrics
    env.close()


def test_statistics_are_applied_on_load(trained):
    """The loaded policy acts as the in-training one did behind its VecNormalize."""
    run = trained["SAC"]
    model = algorithm("SAC").load(run.last_path, device="cpu")
    normalizer = SB3Policy.load(run.last_path, "SAC").normalizer
    assert normalizer is not None and normalizer.obs_rms.count > 100
    env = gym.make(NAV)
    loaded = load_agent(parse_agent_spec(f"sb3:{run.last_path}"), env).policy
    raw_differs = False
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        expected, _ = model.predict(normalizer.normalize_obs(obs), deterministic=True)
        np.testing.assert_allclose(loaded.act(obs), expected, rtol=1e-6, atol=1e-7)
        raw, _ = model.predict(obs, deterministic=True)
        raw_differs |= not np.allclose(raw, expected)
    assert raw_differs  # the statistics matter to these actions
    env.close()


def test_wrong_checkpoints_are_refused(trained, tmp_path):
    run = trained["PPO"]
    model = algorithm("PPO").load(run.last_path, device="cpu")
    reach = gym.make(REACH)
    with pytest.raises(ValueError, match=f"was trained on {NAV}, not on {REACH}"):
        load_agent(parse_agent_spec(f"sb3:{run.last_path}"), reach)
    # A plain SB3 zip (no recorded id) of another observation size.
    plain = tmp_path / "plain.zip"
    algorithm("PPO")("MlpPolicy", gym.make(NAV), n_steps=64, device="cpu").save(plain)
    with pytest.raises(ValueError, match=r"is not a policy for mppi_gym/PandaReach-v0: it takes "
                                         r"observations \(23,\)"):
        load_agent(parse_agent_spec(f"sb3:{plain}"), reach)
    reach.close()
    nav = gym.make(NAV)
    # Statistics named in the checkpoint but missing.
    lost = tmp_path / "lost.zip"
    save_checkpoint(model, lost, env_id=NAV, reward="shaped",
                    normalizer=VecNormalize(DummyVecEnv([lambda: gym.make(NAV)])))
    stats_path(lost).unlink()
    with pytest.raises(ValueError, match=r"trained on normalised observations, but its "
                                         r"statistics .*lost\.vecnormalize\.pkl are missing"):
        load_agent(parse_agent_spec(f"sb3:{lost}"), nav)
    # Statistics of another observation size (PandaReach's).
    VecNormalize(DummyVecEnv([lambda: gym.make(REACH)])).save(str(stats_path(lost)))
    with pytest.raises(ValueError, match=r"statistics are for observations \(37,\), the policy "
                                         r"takes \(23,\)"):
        load_agent(parse_agent_spec(f"sb3:{lost}"), nav)
    nav.close()


def test_train_script_writes_checkpoints_curve_and_report(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "train_sb3.py"
    spec = importlib.util.spec_from_file_location("train_sb3", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "run"
    assert script.main([REACH, "--algo", "SAC", "--reward", "shaped", "--timesteps", "150",
                        "--reward-weight", "contact=7",
                        "--hp", "learning_starts=50", "--hp", "batch_size=32",
                        "--eval-every", "100", "--eval-episodes", "1", "--episodes", "2",
                        "--out", str(out)]) == 0
    for name in ("model.zip", "model.vecnormalize.pkl", "last.zip", "last.vecnormalize.pkl",
                 "curve.png"):
        assert (out / name).is_file(), name
    doc = json.loads((out / "report.json").read_text())
    assert doc["env_id"] == REACH and doc["reward"] == "shaped" and "--timesteps 150" in \
        doc["command"]
    assert doc["machine"]["cpu"] and doc["rl_versions"]["stable-baselines3"]
    training = doc["training"]
    assert training["timesteps"] == 150 and training["hyperparameters"]["batch_size"] == 32
    assert training["hyperparameters"]["gamma"] == 0.95  # the FetchReach-v1 entry's
    assert training["env_kwargs"]["reward_weights"]["gamma"] == 0.95
    assert training["env_kwargs"]["reward_weights"]["contact"] == 7  # over the task's 2
    assert [p["steps"] for p in training["curve"]] == [100, 150]
    assert [e["seed"] for e in doc["episodes"]] == [0, 1] and doc["summary"]["episodes"] == 2
    assert doc["agent"]["vecnormalize"]["path"].endswith("model.vecnormalize.pkl")
    assert doc["last_checkpoint"]["summary"]["episodes"] == 2


def test_resume_goes_on_from_a_checkpoint_with_its_statistics(trained, tmp_path):
    first = trained["features"]  # SAC, point_nav features, 2 worlds, 256 steps
    last = first.last_path
    before = load_agent(parse_agent_spec(f"sb3:{last}"), gym.make(NAV)).policy.normalizer
    run = train(NAV, "SAC", "shaped", 128, tmp_path, overrides={"learning_starts": 100},
                eval_every=64, eval_episodes=1, shaping_gamma=1.0, features="point_nav",
                n_envs=2, resume=last)
    assert run.resumed_from == last and run.resumed_steps == first.trained_steps
    assert run.trained_steps == first.trained_steps + 128
    assert [p.steps for p in run.curve] == [first.trained_steps + 64, first.trained_steps + 128]
    after = load_agent(parse_agent_spec(f"sb3:{run.last_path}"), gym.make(NAV)).policy.normalizer
    # Kept, then updated: 128 steps and the 2 worlds' first observations.
    assert after.obs_rms.count == pytest.approx(before.obs_rms.count + 128 + 2)
    with pytest.raises(ValueError, match=r"was trained with .*'features': 'point_nav'"):
        train(NAV, "SAC", "shaped", 10, tmp_path / "raw", resume=last)  # no feature map
    with pytest.raises(ValueError, match="resume: no checkpoint at"):
        train(NAV, "SAC", "shaped", 10, tmp_path / "none", resume=tmp_path / "missing.zip")


def test_a_wall_limit_stops_training_and_still_saves(tmp_path):
    run = train(NAV, "SAC", "shaped", 10_000, tmp_path, eval_every=5_000, eval_episodes=1,
                overrides={"learning_starts": 10, "batch_size": 16}, wall_limit_s=1.0)
    assert 0 < run.trained_steps < 10_000 and run.wall_limit_s == 1.0
    assert run.curve[-1].steps == run.trained_steps  # evaluated where it stopped
    assert (tmp_path / "last.zip").is_file() and (tmp_path / "model.zip").is_file()
    assert run.record()["train_steps_per_s"] > 0
    with pytest.raises(ValueError, match="wall_limit_s must be > 0"):
        train(NAV, "SAC", "shaped", 100, tmp_path, wall_limit_s=0)


def test_task_options_reach_every_world_of_a_run(tmp_path, monkeypatch):
    made = []
    real_make = gym.make

    def make(env_id, **kwargs):
        made.append(kwargs)
        return real_make(env_id, **kwargs)

    monkeypatch.setattr(gym, "make", make)
    run = train(BOX, "SAC", "shaped", 16, tmp_path, eval_every=16, eval_episodes=1,
                overrides={"learning_starts": 8, "batch_size": 8}, features="mobile_push",
                env_options={"start": "B", "max_episode_steps": 4})
    assert run.env_kwargs["start"] == "B" and run.env_kwargs["reward"] == "shaped"
    # the probe, the training world and the learning curve's world
    assert len(made) >= 3 and all(k.get("start") == "B" for k in made)
    with pytest.raises(ValueError, match=r"env_options \['reward'\] set the reward"):
        train(BOX, "SAC", "shaped", 10, tmp_path, env_options={"reward": "cost"})


def test_reward_weights_over_the_tasks_are_checked(tmp_path):
    with pytest.raises(ValueError, match=r"unknown shaped-reward weights \['contakt'\]"):
        train(REACH, "SAC", "shaped", 10, tmp_path, reward_weights={"contakt": 10.0})
    with pytest.raises(ValueError, match="need reward='shaped'"):
        train(REACH, "SAC", "cost", 10, tmp_path, reward_weights={"contact": 10.0})


def test_a_feature_policy_sees_the_features_as_in_training(trained):
    run = trained["features"]
    assert run.features == "point_nav" and run.env_kwargs["reward_weights"].gamma == 1.0
    assert run.n_envs == 2 and [p.steps for p in run.curve] == [128, 256]  # two worlds a step
    env = gym.make(NAV)
    loaded = load_agent(parse_agent_spec(f"sb3:{run.last_path}"), env)
    assert loaded.settings["features"] == "point_nav"
    fmap = feature_map("point_nav", env.unwrapped.task)
    model = algorithm("SAC").load(run.last_path, device="cpu")
    normalizer = loaded.policy.normalizer
    assert model.observation_space.shape == (20,) and normalizer.obs_rms.mean.shape == (20,)
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        expected, _ = model.predict(normalizer.normalize_obs(fmap(obs)), deterministic=True)
        np.testing.assert_allclose(loaded.policy.act(obs), expected, rtol=1e-6, atol=1e-7)
    assert run_episode(gym.make(NAV, max_episode_steps=5), loaded.policy, seed=0).steps == 5
    with pytest.raises(ValueError, match="trained on the feature map 'point_nav', not None"):
        SB3Policy.load(run.last_path, "SAC")
    reach = gym.make(REACH)
    with pytest.raises(ValueError, match=f"was trained on {NAV}"):
        load_agent(parse_agent_spec(f"sb3:{run.last_path}"), reach)
    env.close()
    reach.close()
