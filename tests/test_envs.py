"""Every registered id is a valid Gymnasium env; each task's success is reached by MPPI."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import PUSHER_XML
from gymnasium.utils.env_checker import check_env

import mppi_gym
from mppi_gym.agents import MPPIAgent
from mppi_gym.envs import TASKS, TaskEnv
from mppi_gym.evaluation import run_episode
from mppi_gym.tasks import Episode, EpisodeMetrics, Task
from mppi_gym.tasks.point_nav import NUM_OBSTACLES, ROBOT_RADIUS

IDS = [s.id for s in TASKS]


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_reset_is_seeded_and_info_has_the_cost_terms(env_id):
    env = gym.make(env_id)
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    c, _ = env.reset(seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    _obs, reward, _terminated, _truncated, info = env.step(env.action_space.sample() * 0)
    terms = [k for k in info if k.startswith("cost_")]
    assert terms and reward == pytest.approx(-sum(info[k] for k in terms), rel=1e-5)
    assert "is_success" in info
    env.close()


def test_unknown_id_is_a_clear_error():
    with pytest.raises(gym.error.Error, match="provides versioned environments: \\[ `v0` \\]"):
        gym.make("mppi_gym/PointNav-v9")
    with pytest.raises(gym.error.Error, match="`Foo` doesn't exist in namespace mppi_gym"):
        gym.make("mppi_gym/Foo-v0")


def test_point_nav_layout():
    env = gym.make("mppi_gym/PointNav-v0")
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        goal = obs[6:8]
        obstacles = obs[8:].reshape(NUM_OBSTACLES, 3)
        assert np.linalg.norm(goal) == pytest.approx(3.5)
        assert np.all((obstacles[:, 2] >= 0.2) & (obstacles[:, 2] <= 0.5))
        for x, y, r in obstacles:
            assert np.hypot(x, y) > r + ROBOT_RADIUS  # start not covered
            assert np.hypot(x - goal[0], y - goal[1]) > r + ROBOT_RADIUS  # goal not covered
            # between start and goal: the projection on the start-goal line lies on it
            along = np.dot([x, y], goal) / 3.5
            assert 0.0 <= along <= 3.5
        # The world's model holds the same obstacles the observation reports.
        model = env.unwrapped.model
        for i, (x, y, r) in enumerate(obstacles):
            geom = model.geom(f"obstacle{i}")
            np.testing.assert_allclose(geom.pos[:2], [x, y])
            assert geom.size[0] == pytest.approx(r)
    env.close()


def test_point_nav_contact_is_seen_and_counted():
    env = gym.make("mppi_gym/PointNav-v0")
    obs, _ = env.reset(seed=0)
    obstacle = obs[8:11]
    direction = obstacle[:2] / np.linalg.norm(obstacle[:2])
    info = {}
    for _ in range(60):  # drive straight into the first obstacle
        obs, _reward, _terminated, _truncated, info = env.step(
            np.array([*(1.5 * direction), 0.0], dtype=np.float32))
    assert info["contact_count"] > 0 and info["cost_collision"] > 0
    assert info["min_clearance"] < 0 and not info["is_success"]
    env.close()


def test_mppi_solves_point_nav():
    """MPPI on its default settings reaches the goal without contact (3 seeded episodes)."""
    env = gym.make("mppi_gym/PointNav-v0")
    agent = MPPIAgent(env.unwrapped.task, engine="mujoco")
    for seed in range(3):
        result = run_episode(env, agent, seed)
        assert result.is_success, result.metrics
        assert result.metrics["contact_count"] == 0
        assert result.metrics["time_to_goal"] < 3.5
        assert result.metrics["path_length"] >= 3.5 - 0.1
    env.close()
    agent.close()


def test_point_nav_layouts_never_box_themselves_in():
    """Seeds whose first obstacles leave no room for the rest still get a full layout.

    Found by PPO training, which resets thousands of times: greedy placement used to give up.
    """
    # With radii 0.35-0.5 m about one layout in eight must be started again.
    env = gym.make("mppi_gym/PointNav-v0", radius_range=(0.35, 0.5))
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        obstacles = obs[8:].reshape(NUM_OBSTACLES, 3)
        for i in range(NUM_OBSTACLES):
            for j in range(i):
                gap = np.linalg.norm(obstacles[i, :2] - obstacles[j, :2])
                assert gap >= obstacles[i, 2] + obstacles[j, 2] + 2 * ROBOT_RADIUS + 0.1
    env.close()
    with pytest.raises(RuntimeError, match="could not place the obstacles"):
        gym.make("mppi_gym/PointNav-v0", radius_range=(2.0, 2.0)).reset(seed=0)


def test_bad_task_options_are_named_with_the_valid_ones():
    with pytest.raises(TypeError, match=r"PointNavTask has no option 'goal_distanse'; its "
                                         r"options: goal_distance, radius_range"):
        gym.make("mppi_gym/PointNav-v0", goal_distanse=2.0)
    with pytest.raises(TypeError, match=r"no option 'colour'.*\(mppi_gym/PandaPush-v0\)"):
        mppi_gym.make_task("mppi_gym/PandaPush-v0", colour="red")
    with pytest.raises(TypeError, match=r"goal_distance must be a number, got 'far'"):
        gym.make("mppi_gym/PointNav-v0", goal_distance="far")
    with pytest.raises(TypeError, match=r"radius_range must be a pair \(low, high\)"):
        gym.make("mppi_gym/PointNav-v0", radius_range=0.3)
    with pytest.raises(ValueError, match="lateral_spread must be > 0, got -1"):
        gym.make("mppi_gym/PointNav-v0", lateral_spread=-1)
    with pytest.raises(TypeError, match="randomization must be a Randomization, got dict"):
        gym.make("mppi_gym/PointNav-v0", randomization={"body_mass": {}})
    with pytest.raises(ValueError, match=r"width must be a positive int \(pixels\), got -5"):
        gym.make("mppi_gym/PointNav-v0", render_mode="rgb_array", width=-5)
    with pytest.raises(ValueError, match=r"height must be a positive int \(pixels\), got 2\.5"):
        gym.make("mppi_gym/PointNav-v0", height=2.5)
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        gym.make("mppi_gym/PointNav-v0", render_mode="rgb")


# --- issue 31: the world checks the episodes a task draws, and draws them on a clean model -----

class NoMetrics(EpisodeMetrics):
    def step(self, model, data, time):
        return {"is_success": False}


class PusherWorld(Task):
    """The conftest pusher as a world whose scene shifts the box geom along x; ``corrupt``
    spoils one field of the Episode it draws. It records the box geom's offset in the model
    each ``sample_episode`` is handed."""

    goal_dim = 2
    scene_dim = 1
    corrupt: dict = {}  # noqa: RUF012 - a test's knob, read only

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.seen: list[np.ndarray] = []

    def spec(self):
        return mujoco.MjSpec.from_string(PUSHER_XML)

    def cost_terms(self, traj, controls, goal):
        return {"goal": jnp.linalg.norm(traj.sensor("tip_pos")[..., :2] - goal, axis=-1)}

    def scene_edits(self, model, scene):
        return {"geom_pos": ([model.geom("box").id], [[scene[0], 0.0, 0.0]])}

    def sample_episode(self, model, rng):
        self.seen.append(model.geom_pos[model.geom("box").id].copy())
        episode = Episode(np.zeros(self.nq), np.zeros(self.nv), np.zeros(2),
                          np.array([rng.uniform(0.2, 0.5)]))
        return dataclasses.replace(episode, **self.corrupt) if self.corrupt else episode

    def episode_metrics(self, model, data, episode):
        return NoMetrics()


def test_sample_episode_gets_the_model_without_the_last_episodes_edits():
    env = TaskEnv(PusherWorld())
    box = env.model.geom("box").id
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        assert env.model.geom_pos[box][0] == pytest.approx(obs[-1])  # this episode's scene
    np.testing.assert_array_equal(env.task.seen, np.zeros((3, 3)))  # as compiled, each time
    env.close()


@pytest.mark.parametrize(("corrupt", "error", "message"), [
    ({"goal": np.zeros(3)}, ValueError, r"with goal of shape \(3,\), expected \(2,\)"),
    ({"qpos": np.zeros(2)}, ValueError, r"with qpos of shape \(2,\), expected \(9,\)"),
    ({"qvel": np.zeros((8, 1))}, ValueError, r"with qvel of shape \(8, 1\), expected \(8,\)"),
    ({"scene": np.zeros(0)}, ValueError, r"with scene of shape \(0,\), expected \(1,\)"),
    ({"qvel": np.full(8, np.nan)}, ValueError, r"whose qvel holds NaN or inf"),
    ({"goal": ["a", "b"]}, TypeError, r"whose goal is not numbers"),
])
def test_the_world_refuses_a_wrong_episode_by_field(corrupt, error, message):
    class Wrong(PusherWorld):
        pass

    Wrong.corrupt = corrupt
    env = TaskEnv(Wrong())
    with pytest.raises(error, match=r"Wrong\.sample_episode returned an Episode " + message):
        env.reset(seed=0)
    env.close()


def test_the_world_refuses_a_sample_episode_that_returns_no_episode():
    class Tuple(PusherWorld):
        def sample_episode(self, model, rng):
            return (np.zeros(self.nq), np.zeros(self.nv), np.zeros(2), np.zeros(1))

    env = TaskEnv(Tuple())
    with pytest.raises(TypeError, match=r"Tuple\.sample_episode must return an Episode, got tuple"):
        env.reset(seed=0)
    env.close()
