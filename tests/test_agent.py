"""The MPPI agent: one step against the formulas, special samples, NaN handling, bad input."""

from __future__ import annotations

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import PUSHER_XML

import mppi_gym
from mppi_gym.agents import MPPIAgent, MPPIConfig
from mppi_gym.engines import State
from mppi_gym.planners.formulas import discounted_cost, importance_weights, time_shift
from mppi_gym.planners.jit import jit_update
from mppi_gym.randomization import Randomization
from mppi_gym.settings import MujocoSettings, PlannerSettings, WarpSettings
from mppi_gym.tasks import Task


@dataclasses.dataclass(frozen=True)
class ReachWeights:
    goal: float = 1.0


class PusherReach(Task):
    """Move the pusher tip to a goal; ``nan_every`` makes some rollouts' costs NaN."""

    goal_dim = 2
    Weights = ReachWeights
    default_mppi = MPPIConfig(num_samples=16, horizon=8, sigma=0.5, num_variants=1)
    nan_every = 0  # 0: no NaN; n: every n-th rollout (from 0) costs NaN; 1: all

    def spec(self) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_string(PUSHER_XML)

    def cost_terms(self, traj, controls, goal):
        distance = jnp.linalg.norm(traj.sensor("tip_pos")[..., :2] - goal, axis=-1)
        if self.nan_every:
            rows = jnp.arange(distance.shape[0])[:, None] % self.nan_every == 0
            distance = jnp.where(rows, jnp.nan, distance)
        return {"goal": self.weights.goal * distance}


def obs_for(task: Task, goal=(0.0, 0.5)) -> np.ndarray:
    return task.make_obs(np.zeros(task.nq), np.zeros(task.nv), np.asarray(goal), np.zeros(0))


@pytest.fixture
def agent():
    a = MPPIAgent(PusherReach(), engine="mujoco")
    yield a
    a.close()


def test_one_step_is_the_papers_update(agent):
    obs = obs_for(agent.task)
    action = agent.act(obs)
    d = agent.last
    # Recompute the update from the rollouts the agent itself saw.
    costs = agent.task.total_cost(d.rollouts, jnp.asarray(d.controls), jnp.asarray([0.0, 0.5]))
    s = np.asarray(discounted_cost(costs, agent.config.gamma))
    np.testing.assert_allclose(d.costs, s, rtol=1e-5)
    w, eta = importance_weights(jnp.asarray(s), jnp.asarray(agent.config.beta))
    np.testing.assert_allclose(d.weights, np.asarray(w), rtol=1e-5, atol=1e-7)
    assert d.eta == pytest.approx(float(eta), rel=1e-5)
    best = np.einsum("k,ktu->tu", np.asarray(w), d.controls)
    np.testing.assert_allclose(action, best[0], rtol=1e-5, atol=1e-6)
    # The warm start is the shifted plan; the next call perturbs around it.
    agent.act(obs)
    np.testing.assert_allclose(agent.last.controls[0], np.asarray(time_shift(best)), atol=1e-5)
    assert d.min_cost == pytest.approx(s.min(), rel=1e-5)
    assert 1.0 <= d.ess <= agent.config.num_samples and d.plan_time_s > 0
    assert d.rollouts.qpos.shape == (16, 8, agent.task.nq)


def test_the_cost_follows_a_new_goal(agent):
    """The agent keeps the goal on the device between calls; a new goal must still reach it."""
    agent.act(obs_for(agent.task, (0.0, 0.5)))
    agent.act(obs_for(agent.task, (0.5, 0.0)))
    d = agent.last
    costs = agent.task.total_cost(d.rollouts, jnp.asarray(d.controls), jnp.asarray([0.5, 0.0]))
    np.testing.assert_allclose(d.costs, np.asarray(discounted_cost(costs, agent.config.gamma)),
                               rtol=1e-5)


@pytest.mark.parametrize("options", [
    {"pinned_host": True},  # the GPU default, here on the CPU's pinned memory
    {"xla_command_buffers": False},  # XLA must keep knowing the option's name
])
def test_update_variants_act_the_same(options):
    """How the update is compiled (its action written straight into pinned host memory, XLA's
    CUDA graphs off) must change nothing but speed: the same actions and plans, bit for bit."""
    plain = MPPIAgent(PusherReach(), engine="mujoco")
    other = MPPIAgent(PusherReach(), engine="mujoco", **options)
    obs = obs_for(plain.task)
    for _ in range(3):
        np.testing.assert_array_equal(plain.act(obs), other.act(obs))
        np.testing.assert_array_equal(plain.last.controls, other.last.controls)


def test_pinned_update_writes_to_host_memory():
    def update(x):
        return {"host": x[:2] * 2.0, "next_controls": x + 1.0, "next_state": x[0],
                "costs": x, "weights": x}

    (device,) = jnp.zeros(1).devices()
    out = jit_update(update, device, pinned=True)(jnp.arange(4.0))
    assert out["host"].sharding.memory_kind == "pinned_host"
    assert out["next_controls"].sharding.memory_kind == "device"
    np.testing.assert_array_equal(np.asarray(out["host"]), [0.0, 2.0])
    plain = jax.jit(update)(jnp.arange(4.0))
    assert plain["host"].sharding.memory_kind == "device"


def test_special_samples(agent):
    agent.act(obs_for(agent.task))
    assert np.all(agent.last.controls[0] == 0.0)  # warm start (all zero at first) + zero noise
    assert np.all(agent.last.controls[1] == 0.0)  # the brake sequence
    agent.act(obs_for(agent.task))
    assert np.any(agent.last.controls[0] != 0.0)  # now the (non-zero) warm start
    assert np.all(agent.last.controls[1] == 0.0)  # the brake stays zero


def test_beta_adapts_towards_the_eta_band(agent):
    obs = obs_for(agent.task)
    betas, etas = [], []
    for _ in range(30):
        agent.act(obs)
        betas.append(agent.last.beta)
        etas.append(agent.last.eta)
    for beta, eta, following in zip(betas, etas, betas[1:], strict=False):
        expected = 0.9 * beta if eta > 10 else 1.2 * beta if eta < 5 else beta
        assert following == pytest.approx(expected, rel=1e-6)
    assert len(set(betas)) > 1  # the rule did act


def test_nan_rollouts_get_zero_weight():
    task = PusherReach()
    task.nan_every = 3
    agent = MPPIAgent(task, engine="mujoco")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # some NaN rollouts are no reason to warn
        agent.act(obs_for(task))
    w = agent.last.weights
    assert np.all(w[::3] == 0.0) and w.sum() == pytest.approx(1.0, rel=1e-5)
    assert agent.last.num_finite == 16 - len(range(0, 16, 3))


def test_all_nan_rollouts_brake_and_warn():
    task = PusherReach()
    task.nan_every = 1
    agent = MPPIAgent(task, engine="mujoco")
    with pytest.warns(RuntimeWarning, match="every MPPI rollout has a NaN"):
        action = agent.act(obs_for(task))
    np.testing.assert_array_equal(action, np.zeros(2))
    assert agent.last.num_finite == 0


def test_samples_a_rollout_budget_leaves_out_get_zero_weight():
    full = MPPIAgent(PusherReach(), engine="mujoco")
    full.act(obs_for(full.task))
    assert full.last.num_rolled == 16
    # A budget no slice can meet: one thread rolls out the first of 4 slices (samples 0-3).
    short = MPPIAgent(PusherReach(), engine="mujoco",
                      settings=MujocoSettings(budget_ms=1e-6, chunks=4, nthread=1))
    short.act(obs_for(short.task))
    last = short.last
    assert last.num_rolled == 4 and last.num_finite == 4 and last.num_diverged == 0
    assert np.all(np.isinf(np.asarray(last.costs)[4:]))
    w = np.asarray(last.weights)
    assert np.all(w[4:] == 0.0) and w[:4].sum() == pytest.approx(1.0, rel=1e-5)
    # The samples it did roll out cost what they cost in the full rollout.
    np.testing.assert_allclose(np.asarray(last.costs)[:4], np.asarray(full.last.costs)[:4],
                               rtol=1e-6)


def test_reproducible_from_the_seed():
    def actions(seed):
        a = MPPIAgent(PusherReach(), dataclasses.replace(PusherReach.default_mppi, seed=seed),
                      engine="mujoco")
        return np.stack([a.act(obs_for(a.task)) for _ in range(3)])

    np.testing.assert_array_equal(actions(1), actions(1))
    assert not np.allclose(actions(1), actions(2))


def test_reset_forgets_the_warm_start(agent):
    obs = obs_for(agent.task)
    first = agent.act(obs)
    agent.act(obs)
    agent.reset()
    np.testing.assert_array_equal(agent.act(obs), first)


def test_predict_batches_with_own_warm_starts(agent):
    batch = np.stack([obs_for(agent.task, (0.0, 0.5)), obs_for(agent.task, (0.5, 0.0))])
    actions, state = agent.predict(batch)
    assert actions.shape == (2, 2) and state is None
    # Row 1 is planned from its own (zero) warm start: the same as a lone first call.
    fresh = MPPIAgent(PusherReach(), engine="mujoco")
    fresh.act(batch[0])
    np.testing.assert_allclose(actions[1], fresh.predict(batch[1], episode_start=[True])[0],
                               atol=1e-6)
    single, _ = agent.predict(batch[0])
    assert single.shape == (2,)
    with pytest.raises(ValueError, match=r"\(obs_dim,\) or \(n, obs_dim\)"):
        agent.predict(batch[None])
    with pytest.raises(ValueError, match=r"episode_start has shape \(3,\), expected \(2,\)"):
        agent.predict(batch, episode_start=[True, False, True])
    with pytest.raises(ValueError, match="episode_start has 2 entries for one observation"):
        agent.predict(batch[0], episode_start=[True, False])


def test_bad_observations_are_rejected(agent):
    with pytest.raises(ValueError, match=r"observation has shape \(5,\), expected \(19,\)"):
        agent.act(np.zeros(5))
    obs = obs_for(agent.task)
    obs[3] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf at indices \[3\]"):
        agent.act(obs)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"num_samples": 0}, r"num_samples \(K\) must be >= 1"),
        ({"horizon": 0}, r"horizon \(T\) must be >= 1"),
        ({"sigma": -0.1}, "sigma must be finite and > 0"),
        ({"sigma": (0.1, -1.0)}, "sigma must be finite and > 0"),
        ({"sigma": 0.0}, r"sigma must be finite and > 0 .*got 0\.0"),  # would plan zero forever
        ({"sigma": (0.1, 0.0)}, r"sigma must be finite and > 0 .*got \(0\.1, 0\.0\)"),
        ({"seed": -1}, "seed must be a non-negative int .*got -1"),
        ({"eta_min": 10.0, "eta_max": 5.0}, "eta_min < eta_max"),
        ({"gamma": 0.0}, r"gamma must lie in \(0, 1\]"),
        ({"beta": -1.0}, "beta must be > 0"),
        ({"num_variants": 0}, "num_variants must lie in"),
        ({"noise": "uniform"}, "noise must be 'halton' or 'gaussian'"),
        ({"num_samples": 8, "eta_max": 20.0, "eta_min": 5.0}, "exceeds num_samples"),
    ],
)
def test_impossible_configs_are_rejected(overrides, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(MPPIConfig(), **overrides)


def test_sigma_must_match_the_controls():
    config = dataclasses.replace(PusherReach.default_mppi, sigma=(0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match="sigma has 3 entries but the model has nu=2"):
        MPPIAgent(PusherReach(), config, engine="mujoco")


def test_unknown_ids_and_engines():
    with pytest.raises(ValueError, match="unknown task id 'mppi_gym/Nope-v0'"):
        mppi_gym.make_agent("mppi_gym/Nope-v0")
    with pytest.raises(TypeError, match="MPPIAgent takes a Task, got 'mppi_gym/PointNav-v0'"):
        MPPIAgent("mppi_gym/PointNav-v0")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown engine 'physx'"):
        MPPIAgent(PusherReach(), engine="physx")


def test_planner_options_reach_the_planner_copies_only():
    class Fast(PusherReach):
        default_planner = PlannerSettings(options={"iterations": 3, "ls_iterations": 4})

    agent = MPPIAgent(Fast(), engine="mujoco")
    assert all(v.opt.iterations == 3 and v.opt.ls_iterations == 4 for v in agent.variants)
    assert Fast().spec().compile().opt.iterations == 100  # the world's model is untouched
    with pytest.raises(ValueError, match=r"'iteratoins' is not a field of mujoco\.MjOption; "
                                         "valid fields: ccd_iterations"):
        PlannerSettings(options={"iteratoins": 3})


def test_the_task_gives_the_planner_its_model_copies():
    class Varied(PusherReach):
        default_randomization = Randomization(body_mass={"box": 0.3})
        default_planner = PlannerSettings(options={"iterations": 3}, substeps=2)

    task = Varied()
    models = task.planner_models(4, seed=7)
    nominal = task.spec().compile()
    box = nominal.body("box").id
    assert len(models.variants) == 4 and models.randomization is task.randomization
    # The nominal copy is the planner's model unrandomized; every copy has its options.
    assert models.model.body_mass[box] == nominal.body_mass[box]
    masses = [v.body_mass[box] for v in models.variants]
    assert len(set(masses)) == 4
    assert all(abs(m / nominal.body_mass[box] - 1) <= 0.3 for m in masses)
    for copy in (models.model, *models.variants):
        assert copy.opt.iterations == 3
        assert copy.opt.timestep == pytest.approx(task.control_dt / 2)
    # The same seed, the same draws; and they are what the planner rolls out.
    assert masses == [v.body_mass[box] for v in task.planner_models(4, seed=7).variants]
    agent = MPPIAgent(task, config=dataclasses.replace(task.mppi, num_variants=4, seed=7),
                      engine="mujoco")
    assert masses == [v.body_mass[box] for v in agent.variants]


def test_planner_substeps_keep_the_control_step_and_leave_the_world_alone():
    class Fine(PusherReach):
        substeps = 4  # the world: 4 x 0.01 s per control step

    task = Fine(planner=PlannerSettings(substeps=1))
    agent = MPPIAgent(task, engine="mujoco")
    assert task.planner_substeps == 1 and agent.engine.substeps == 1
    assert all(v.opt.timestep == pytest.approx(0.04) for v in agent.variants)
    world = task.spec().compile()
    assert world.opt.timestep == pytest.approx(0.01)
    # Full speed in x for T control steps: the planner's one coarse step per control step
    # covers the same time as the world's four, so the pusher ends up where the world's does
    # (a time step left at 0.01 would cover a quarter of the time and a quarter of the way).
    T = agent.config.horizon
    controls = np.zeros((agent.config.num_samples, T, task.nu))
    controls[..., 0] = 1.0
    start = State(world.qpos0.copy(), np.zeros(task.nv))
    traj = agent.engine.rollout(start, jnp.asarray(controls))
    data = mujoco.MjData(world)
    data.ctrl[:] = controls[0, 0]
    mujoco.mj_step(world, data, nstep=4 * T)
    planner_x = float(np.asarray(traj.qpos)[0, -1, 0])
    assert data.qpos[0] > 0.25
    assert planner_x == pytest.approx(data.qpos[0], abs=0.03)  # the coarse step lags a little
    agent.close()
    with pytest.raises(ValueError, match=r"PlannerSettings\.substeps must be a positive int"):
        PlannerSettings(substeps=0)
    with pytest.raises(ValueError, match=r"set substeps or options\['timestep'\], not both"):
        PlannerSettings(substeps=1, options={"timestep": 0.01})


def test_malformed_task_models_are_named(tmp_path):
    bad_xml = tmp_path / "broken.xml"
    bad_xml.write_text("<mujoco><worldbody><body></worldbody></mujoco>")
    no_compile = tmp_path / "no_compile.xml"
    no_compile.write_text('<mujoco><worldbody><geom type="box"/></worldbody>'
                          '<sensor><framepos objtype="site" objname="nowhere"/></sensor></mujoco>')

    class Broken(PusherReach):
        model_file = str(bad_xml)  # an absolute path: a task outside the package
        spec = Task.spec  # read model_file, unlike PusherReach

    class NoCompile(Broken):
        model_file = str(no_compile)

    class Missing(Broken):
        model_file = str(tmp_path / "missing.xml")

    with pytest.raises(ValueError, match=r"broken\.xml is not valid MJCF"):
        Broken()
    with pytest.raises(ValueError, match=r"the model of task NoCompile \(.*no_compile\.xml\) "
                                         "does not compile"):
        NoCompile()

    class NoFile(Task):
        def cost_terms(self, traj, controls, goal):
            return {}

    with pytest.raises(TypeError, match=r"task NoFile has no model_file \(got None\): set"):
        NoFile()
    with pytest.raises(FileNotFoundError, match=r"missing\.xml does not exist"):
        Missing()


def test_task_engine_settings_and_what_the_caller_passes():
    class Threaded(PusherReach):
        default_planner = PlannerSettings(mujoco=MujocoSettings(nthread=1),
                                          warp=WarpSettings(iterations=2))

    agent = MPPIAgent(Threaded(), engine="mujoco")  # the warp entry must not reach mujoco
    assert agent.engine.settings == MujocoSettings(nthread=1) and agent.engine.nthread == 1
    agent.close()
    agent = MPPIAgent(Threaded(), engine="mujoco", settings=MujocoSettings(nthread=2))
    assert agent.engine.nthread == 2
    agent.close()
    with pytest.raises(TypeError, match="engine 'mujoco' takes MujocoSettings, got WarpSettings"):
        MPPIAgent(Threaded(), engine="mujoco", settings=WarpSettings())


def test_planner_compiler_fields_are_checked():
    with pytest.raises(ValueError, match=r"'fusestatik' is not a field of MjSpec\.compiler"):
        PlannerSettings(compiler={"fusestatik": True})


def test_make_agent_shares_the_worlds_task_and_takes_overrides():
    import gymnasium as gym

    env = gym.make("mppi_gym/PointNav-v0", goal_distance=2.0)
    agent = mppi_gym.make_agent(env, engine="mujoco", num_samples=32)
    assert agent.task is env.unwrapped.task and agent.task.goal_distance == 2.0
    assert agent.config.num_samples == 32 and agent.config.horizon == agent.task.mppi.horizon
    agent.close()
    agent = mppi_gym.make_agent("mppi_gym/PointNav-v0", engine="mujoco")
    assert agent.config == agent.task.mppi
    agent.close()
    with pytest.raises(TypeError, match="MPPIConfig has no field 'num_sample'"):
        mppi_gym.make_agent(env, engine="mujoco", num_sample=32)
    env.close()


def test_the_settings_named_in_issue_11_fail_where_they_are_given():
    with pytest.raises(TypeError, match=r"MPPIConfig\.num_samples must be int, got 2\.5"):
        MPPIConfig(num_samples=2.5)
    with pytest.raises(ValueError, match=r"MujocoSettings\.nthread must be a positive int or "
                                         "None, got 0"):
        MujocoSettings(nthread=0)
    with pytest.raises(TypeError, match="config must be an MPPIConfig, got dict"):
        MPPIAgent(PusherReach(), config={"num_samples": 8}, engine="mujoco")


# --- issue 31: wrong task code and wrong use, each refused by name ------------------------------

BAD_COSTS = [
    (lambda traj: jnp.sum(traj.qpos, axis=(1, 2)), ValueError,
     r"term 'x' has shape \(16,\), expected \(K, T\) = \(16, 8\)"),
    (lambda traj: traj.qpos[..., :1], ValueError,
     r"term 'x' has shape \(16, 8, 1\), expected \(K, T\) = \(16, 8\)"),
    (lambda traj: 1.0, ValueError, r"term 'x' has shape \(\), expected \(K, T\)"),
    (lambda traj: np.asarray(traj.qpos)[..., 0], TypeError,
     r"Bad.cost_terms must be pure jax.numpy"),
    (lambda traj: traj.qpos[..., 0] if float(traj.qpos[0, 0, 0]) > 0 else traj.qpos[..., 1],
     TypeError, r"must be pure jax.numpy"),
    (lambda traj: jnp.zeros((16, 8), complex), TypeError, r"term 'x' has dtype complex64"),
]


@pytest.mark.parametrize(("term", "error", "message"), BAD_COSTS)
def test_cost_terms_of_the_wrong_shape_or_numpy_fail_when_the_agent_is_built(term, error,
                                                                              message):
    class Bad(PusherReach):
        def cost_terms(self, traj, controls, goal):
            return {"x": term(traj)}

    with pytest.raises(error, match=message):
        MPPIAgent(Bad(), engine="mujoco")


@pytest.mark.parametrize(("returned", "error", "message"), [
    ({}, ValueError, r"returned no terms; it must return a mapping of names to \(K, T\)"),
    (1.0, TypeError, r"must return a mapping of names to .* got one array of shape \(\)"),
    ({"x": None}, TypeError, r"term 'x' is a NoneType, not an array"),
])
def test_cost_terms_that_are_not_a_mapping_of_arrays_are_named(returned, error, message):
    class Bad(PusherReach):
        def cost_terms(self, traj, controls, goal):
            return returned

    with pytest.raises(error, match=message):
        MPPIAgent(Bad(), engine="mujoco")
    with pytest.raises(error, match=message):
        mppi_gym.envs.TaskEnv(Bad())  # the world checks them too, for K = T = 1


def test_a_cost_error_says_which_cost_and_sizes_raised_it():
    class Typo(PusherReach):
        def cost_terms(self, traj, controls, goal):
            return {"x": traj.sensor("tip_poz")[..., 0]}

    with pytest.raises(KeyError, match="no sensor named 'tip_poz'") as info:
        MPPIAgent(Typo(), engine="mujoco")
    assert "raised by Typo.cost_terms on a trajectory of K=16 rollouts of T=8 steps" in \
        "".join(info.value.__notes__)


def test_substeps_and_a_model_without_actuators_are_refused_by_the_task():
    for substeps in (0, -1, 1.5, True):
        class Sub(PusherReach):
            pass

        Sub.substeps = substeps  # type: ignore[assignment]
        with pytest.raises(ValueError, match=rf"Sub.substeps must be a positive int .*got "
                                             rf"{substeps!r}"):
            Sub()

    class Passive(PusherReach):
        def spec(self):
            spec = mujoco.MjSpec.from_string(PUSHER_XML)
            for actuator in list(spec.actuators):
                spec.delete(actuator)
            return spec

    with pytest.raises(ValueError, match=r"task Passive has no actuators \(nu = 0\): there is "
                                         "nothing to plan"):
        Passive()


def test_a_closed_agent_refuses_to_plan():
    a = MPPIAgent(PusherReach(), engine="mujoco")
    obs = obs_for(a.task)
    a.act(obs)
    a.close()
    a.close()  # twice is harmless
    for call in (lambda: a.act(obs), lambda: a.predict(obs), lambda: a.predict(obs[None])):
        with pytest.raises(RuntimeError, match="this MPPIAgent is closed"):
            call()


def test_observation_batches_ints_and_seeds_of_the_wrong_kind(agent):
    with pytest.raises(ValueError, match=r"observation batch \(0, 19\) is empty: predict needs "
                                         "at least one row"):
        agent.predict(np.zeros((0, agent.task.obs_dim)))
    # Integers are numbers: the same action as the same values as floats.
    obs = obs_for(agent.task, goal=(1.0, -1.0))
    obs[:2] = (1.0, -2.0)
    floats = agent.act(obs)
    agent.reset()
    np.testing.assert_array_equal(agent.act(obs.astype(np.int64)), floats)
    agent.reset()
    np.testing.assert_array_equal(agent.act([int(v) for v in obs]), floats)
    with pytest.raises(TypeError, match="observation must be an array of numbers"):
        agent.act([10**400] * agent.task.obs_dim)  # too large for a float
    with pytest.raises(ValueError, match=r"seed must be a non-negative int .* got -1"):
        agent.reset(seed=-1)
