"""Property-based fuzzing of every input a user hands the library.

Each property: a good input runs (and its output is well formed); a bad one raises one of the
library's user errors (ValueError, TypeError, FileNotFoundError) whose message names what was
wrong. Any other exception, or an error that names nothing, is a bug. Examples are bounded so
that CI stays fast; ``HYPOTHESIS_PROFILE=soak`` runs many more.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from conftest import PUSHER_XML
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mppi_gym.agents import MPPIAgent, MPPIConfig
from mppi_gym.envs.registry import task_options, task_spec
from mppi_gym.randomization import Randomization
from mppi_gym.robots import load_urdf
from mppi_gym.settings import MjxSettings, MujocoSettings, PlannerSettings, WarpSettings
from mppi_gym.tasks import Task

settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                 HealthCheck.too_slow])
settings.register_profile("soak", max_examples=500, deadline=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                 HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

USER_ERRORS = (ValueError, TypeError, FileNotFoundError)

# Values of every kind a typo or a wrong variable could hand over.
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), floats,
                    st.text(max_size=6), st.just(np.float32(0.5)), st.just(np.int64(3)))
values = st.one_of(scalars, st.lists(scalars, max_size=4).map(tuple),
                   st.lists(floats, min_size=2, max_size=2).map(tuple),
                   st.dictionaries(st.text(max_size=4), scalars, max_size=2))


def assert_names(err: BaseException, *names: str) -> None:
    """The error message names at least one of ``names`` (a field, an option, an input)."""
    text = str(err)
    assert text and any(n in text for n in names), f"{type(err).__name__}: {text!r} names none "\
                                                   f"of {names}"


# --------------------------------------------------------------------------- settings


SETTINGS_CLASSES = [MPPIConfig, MujocoSettings, MjxSettings, WarpSettings, PlannerSettings,
                    Randomization]


@pytest.mark.parametrize("cls", SETTINGS_CLASSES, ids=lambda c: c.__name__)
@given(data=st.data())
def test_settings_accept_good_values_and_name_bad_ones(cls, data):
    fields = [f.name for f in dataclasses.fields(cls)]
    keys = data.draw(st.lists(st.sampled_from([*fields, "nonsense_field"]), max_size=3,
                              unique=True))
    kwargs = {k: data.draw(values, label=k) for k in keys}
    try:
        built = cls(**kwargs)
    except USER_ERRORS as err:
        assert_names(err, *keys)
        return
    for k, v in kwargs.items():  # a good value is kept as given (dict options are copied)
        assert getattr(built, k) == v or (isinstance(v, float) and math.isnan(v))


# --------------------------------------------------------------------------- observations


class PusherReach(Task):
    goal_dim = 2
    default_mppi = MPPIConfig(num_samples=8, horizon=4, num_variants=1, eta_min=1.0,
                              eta_max=4.0)

    def spec(self) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_string(PUSHER_XML)

    def cost_terms(self, traj, controls, goal):
        import jax.numpy as jnp

        return {"goal": jnp.linalg.norm(traj.sensor("tip_pos")[..., :2] - goal, axis=-1)}


@pytest.fixture(scope="module")
def agent():
    a = MPPIAgent(PusherReach(), engine="mujoco", settings=MujocoSettings(nthread=1))
    yield a
    a.close()


def observations(obs_dim: int):
    good = st.lists(st.floats(-5, 5), min_size=obs_dim, max_size=obs_dim).map(np.array)
    special = st.lists(st.sampled_from([0.0, np.nan, np.inf, -np.inf, 1e300, -1e30, 1e-300]),
                       min_size=obs_dim, max_size=obs_dim).map(np.array)
    shapes = st.lists(st.integers(0, obs_dim + 2), max_size=3).map(
        lambda s: np.zeros(tuple(s)))
    odd = st.one_of(st.none(), st.text(max_size=5), st.lists(st.text(max_size=2), max_size=3),
                    st.just(np.zeros(obs_dim, dtype=complex)), st.just(object()))
    return st.one_of(good, special, shapes, odd)


@given(obs=observations(19))
def test_act_returns_a_bounded_action_or_names_the_observation(agent, obs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # diverged plans warn, by design
        try:
            action = agent.act(obs)
        except USER_ERRORS as err:
            assert_names(err, "observation")
            return
    assert action.shape == (2,) and np.all(np.isfinite(action))
    assert np.all(np.abs(action) <= 1.0 + 1e-6)  # the velocity servos' ctrlrange


@given(batch=st.integers(1, 3), starts=st.lists(st.booleans(), max_size=4))
def test_predict_takes_one_episode_start_per_row(agent, batch, starts):
    obs = np.zeros((batch, 19))
    try:
        actions, _ = agent.predict(obs, episode_start=starts)
    except USER_ERRORS as err:
        assert len(starts) != batch
        assert_names(err, "episode_start")
        return
    assert len(starts) == batch and actions.shape == (batch, 2)


@pytest.fixture(scope="module")
def point_nav_agent():
    import mppi_gym

    task = mppi_gym.make_task("mppi_gym/PointNav-v0")
    a = MPPIAgent(task, dataclasses.replace(task.mppi, num_samples=16, horizon=4),
                  engine="mujoco", settings=MujocoSettings(nthread=1))
    yield a
    a.close()


# Finite values of every size for the first obstacle's x, y and radius (obs[8:11]).
obstacle_values = st.sampled_from([0.0, 0.4, -2.0, 1e3, -1e6, 1e6, 1.5e6, -1e9, 1e300,
                                   -1e300, 1e-300, -0.3])


@given(obstacle=st.lists(obstacle_values, min_size=3, max_size=3))
@example(obstacle=[1e300, 1e300, 1e300])  # made MuJoCo end the process (mju_makeFrame)
@example(obstacle=[0.5, 0.5, 1e300])
def test_act_refuses_an_obstacle_mujoco_cannot_handle_naming_it(point_nav_agent, point_nav,
                                                                obstacle):
    """A scene value beyond 1e6 m (or a radius <= 0) is refused before MuJoCo sees it, with
    an error naming the geom and the value; within, the agent plans; either way it plans on
    for a good observation afterwards."""
    good, _ = point_nav.reset(seed=0)
    obs = good.astype(float).copy()
    obs[8:11] = obstacle
    x, y, radius = obstacle
    fits = max(abs(x), abs(y)) <= 1e6 and 0 < radius <= 1e6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # diverged plans warn, by design
        try:
            action = point_nav_agent.act(obs)
        except ValueError as err:
            assert not fits, f"{obstacle} fits and was refused: {err}"
            assert_names(err, "obstacle0")
            offending = [v for v in (x, y) if abs(v) > 1e6] or [radius]
            assert any(repr(v) in str(err) for v in offending), err
        else:
            assert fits, f"{obstacle} was accepted"
            assert action.shape == (3,) and np.all(np.isfinite(action))
        action = point_nav_agent.act(good)
    assert action.shape == (3,) and np.all(np.isfinite(action))


# --------------------------------------------------------------------------- worlds


@pytest.fixture(scope="module")
def point_nav():
    env = gym.make("mppi_gym/PointNav-v0")
    yield env
    env.close()


actions = st.one_of(
    st.lists(floats, min_size=2, max_size=2).map(np.array),
    st.lists(st.floats(-1e6, 1e6), min_size=0, max_size=4).map(np.array),
    st.one_of(st.none(), st.text(max_size=3), st.just([[0.0, 0.0]])),
)


@given(action=actions)
def test_step_takes_a_finite_action_or_names_it(point_nav, action):
    point_nav.reset(seed=0)
    nu = point_nav.action_space.shape[0]
    try:
        obs, reward, _, _, info = point_nav.step(action)
    except USER_ERRORS as err:
        assert_names(err, "action")
        return
    assert obs.shape == point_nav.observation_space.shape and np.isfinite(reward)
    assert np.asarray(action, dtype=float).shape == (nu,) and "is_success" in info


ENV_IDS = ["mppi_gym/PointNav-v0", "mppi_gym/PandaReach-v0", "mppi_gym/PandaPush-v0"]
WORLD_OPTIONS = {"randomize_world": st.one_of(st.booleans(), scalars),
                 "width": st.one_of(st.integers(-5, 64), scalars),
                 "height": st.one_of(st.integers(-5, 64), scalars)}


@pytest.mark.parametrize("env_id", ENV_IDS)
@given(data=st.data())
def test_env_options_build_a_world_or_name_the_option(env_id, data):
    from mppi_gym.envs.registry import resolve_task_class

    names = [n for n in task_options(resolve_task_class(task_spec(env_id).task))
             if n not in ("weights", "mppi", "randomization", "planner")]
    keys = data.draw(st.lists(st.sampled_from([*names, *WORLD_OPTIONS]), min_size=1,
                              max_size=2, unique=True))
    kwargs = {k: data.draw(WORLD_OPTIONS.get(k, values), label=k) for k in keys}
    try:
        env = gym.make(env_id, **kwargs)
    except USER_ERRORS as err:
        assert_names(err, *keys)
        return
    try:
        env.reset(seed=0)
    except USER_ERRORS as err:
        assert_names(err, *keys)
    except RuntimeError as err:  # valid options that leave no room for the scene
        assert_names(err, *names)
    finally:
        env.close()


# --------------------------------------------------------------------------- MJCF and URDF


def mutations(text: str):
    """``text`` with a span deleted, replaced by junk, or an attribute value changed."""
    n = len(text)

    def delete(ij):
        i, j = sorted(ij)
        return text[:i] + text[j:]

    def replace(args):
        i, junk = args
        return text[:i] + junk + text[i:]

    spans = st.tuples(st.integers(0, n), st.integers(0, n)).map(delete)
    inserts = st.tuples(st.integers(0, n), st.sampled_from(
        ['"', "<", ">", "</body>", ' size="-1"', ' mass="nan"', ' type="bogus"', "&", "\x00",
         ' limit="x"', ' filename="missing.stl"', ' velocity="inf"'])).map(replace)
    return st.one_of(spans, inserts)


@given(xml=mutations(PUSHER_XML))
def test_a_broken_mjcf_is_refused_naming_the_file(tmp_path_factory, xml):
    path = tmp_path_factory.mktemp("mjcf") / "scene.xml"
    path.write_text(xml, errors="replace")

    class FromFile(Task):
        model_file = str(path)
        spec = Task.spec

        def cost_terms(self, traj, controls, goal):
            return {"zero": 0.0 * traj.qpos[..., 0]}

    try:
        model = FromFile().spec().compile()
    except USER_ERRORS as err:
        assert_names(err, "scene.xml")
        return
    except ValueError:
        raise
    assert model.nq >= 0


URDF = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="arm"><inertial><origin xyz="0 0 0.2"/><mass value="0.5"/><inertia ixx="0.01"
    iyy="0.01" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><cylinder radius="0.03" length="0.4"/></geometry></collision></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <transmission name="t"><joint name="shoulder"/></transmission>
  <gazebo><plugin filename="libgazebo_ros_control.so"/></gazebo>
</robot>
"""


@given(urdf=mutations(URDF))
def test_a_broken_urdf_is_refused_naming_what_is_wrong(tmp_path_factory, urdf):
    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    path.write_text(urdf, errors="replace")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # e.g. an unbounded control, by design
        try:
            spec = load_urdf(path, ee_link="arm")
        except USER_ERRORS as err:
            assert_names(err, "robot.urdf", "arm", "shoulder", "base", "link", "joint")
            return
        model = spec.compile()
    assert model.nu <= 1 and model.nq <= 1


def test_the_unmutated_inputs_are_good(tmp_path):
    path = Path(tmp_path) / "robot.urdf"
    path.write_text(URDF)
    model = load_urdf(path, ee_link="arm").compile()
    assert model.nu == 1 and np.allclose(model.actuator_ctrlrange[0], [-2, 2])
    assert mujoco.MjModel.from_xml_string(PUSHER_XML).nq == 9
