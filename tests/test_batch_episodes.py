"""Several episodes per engine call (issue 34 part 3): the mujoco engine's row groups, planners
built with ``episodes=E`` (``act_batch``, ``predict`` with E rows), ``run_episodes_batched``
and bad input.

Every equivalence is exact: the mujoco engine is deterministic and the batched update runs
each episode's own update, so episode e of a batch must be, bit for bit, the episode a
planner of one episode plays on that seed.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest

import mppi_gym
from mppi_gym.engines import State, make_engine
from mppi_gym.engines.mujoco import MujocoEngine
from mppi_gym.evaluation import EpisodeResult, run_episode, run_episodes_batched
from mppi_gym.planners import PLANNERS, SamplingPlanner
from mppi_gym.settings import MujocoSettings

POINT_NAV = "mppi_gym/PointNav-v0"
PANDA_PUSH = "mppi_gym/PandaPush-v0"
K, T = 16, 4


def planner(env: gym.Env, episodes: int = 1, kind: str = "mppi", **config) -> SamplingPlanner:
    task = env.unwrapped.task
    mppi = dataclasses.replace(task.mppi, num_samples=K, horizon=T, **config)
    return PLANNERS[kind](task, mppi, engine="mujoco", episodes=episodes)


class SeedLength(gym.Wrapper):
    """Truncates episode ``seed`` after ``3 + seed % 4`` steps: episodes of a batch that end
    at different steps, each the same length wherever it runs."""

    def reset(self, *, seed=None, options=None):
        self._left = 3 + (seed or 0) % 4
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._left -= 1
        return obs, reward, terminated, truncated or self._left <= 0, info


def world_maker(env_id: str) -> Callable[[], gym.Env]:
    return lambda: SeedLength(gym.make(env_id))


def comparable(result: EpisodeResult) -> dict:
    """An episode's result without its act times (measurements, not results)."""
    return {k: v for k, v in result.summary().items() if not k.startswith("act_ms")}


# --------------------------------------------------------------------------- the engine


def test_engine_groups_roll_out_their_own_states_and_scenes():
    env = gym.make(POINT_NAV)
    task = env.unwrapped.task
    _, variants, _ = task.planner_models(4, 0)
    obs = [env.reset(seed=s)[0] for s in (0, 1)]
    parts = [task.split_obs(o) for o in obs]
    rng = np.random.default_rng(0)
    controls = rng.uniform(-1, 1, (2 * K, T, variants[0].nu))
    grouped = MujocoEngine(variants, 2 * K, T, 1, MujocoSettings(nthread=2), groups=2)
    for g, p in enumerate(parts):
        grouped.set_group_fields(g, task.scene_edits(grouped.model, p.scene))
    traj = grouped.rollout(State(np.stack([p.qpos for p in parts]),
                                 np.stack([p.qvel for p in parts])), controls)
    for g, p in enumerate(parts):
        _, alone_variants, _ = task.planner_models(4, 0)
        alone = make_engine("mujoco", alone_variants, K, T, settings=MujocoSettings(nthread=2))
        alone.set_fields(task.scene_edits(alone.model, p.scene))
        ref = alone.rollout(State(p.qpos, p.qvel), controls[g * K:(g + 1) * K])
        rows = slice(g * K, (g + 1) * K)
        np.testing.assert_array_equal(traj.qpos[rows], ref.qpos)
        np.testing.assert_array_equal(traj.sensordata[rows], ref.sensordata)
        np.testing.assert_array_equal(traj.diverged[rows], ref.diverged)
    # Group 1's scene is its own: group 0 planned on seed 0's obstacles.
    assert not np.array_equal(parts[0].scene, parts[1].scene)
    # One state for all groups is broadcast to every row.
    both = grouped.rollout(State(parts[0].qpos, parts[0].qvel), controls)
    np.testing.assert_array_equal(both.qpos[:K], traj.qpos[:K])
    grouped.close()
    env.close()


def test_engine_groups_refuse_bad_sizes_states_and_budgets():
    task = mppi_gym.make_task(POINT_NAV)
    _, variants, _ = task.planner_models(2, 0)

    with pytest.raises(ValueError, match="groups must be an int >= 1, got 0"):
        MujocoEngine(variants, K, T, groups=0)
    with pytest.raises(ValueError, match="num_samples=15 is not a multiple of groups=2"):
        MujocoEngine(variants, 15, T, groups=2)
    with pytest.raises(ValueError, match=r"budget_ms=5.0.*groups=2"):
        MujocoEngine(variants, 2 * K, T, 1, MujocoSettings(budget_ms=5.0), groups=2)
    engine = MujocoEngine(variants, 2 * K, T, 1, MujocoSettings(nthread=1), groups=2)
    nq, nv = engine.model.nq, engine.model.nv
    with pytest.raises(ValueError, match=rf"or, one per group, \(2, {nq}\) and \(2, {nv}\)"):
        engine.rollout(State(np.zeros((3, nq)), np.zeros((3, nv))),
                       np.zeros((2 * K, T, engine.model.nu)))
    with pytest.raises(ValueError, match=r"group must be an int in 0..1, got 2"):
        engine.set_group_fields(2, {})
    engine.close()


def test_engines_without_groups_are_refused_by_name():
    task = mppi_gym.make_task(POINT_NAV)
    with pytest.raises(ValueError, match="episodes=2: the 'mjx' engine plans one episode"):
        PLANNERS["mppi"](task, engine="mjx", episodes=2)


def test_warp_plans_each_episode_as_a_lone_warp_planner_does():
    """Two PointNav worlds (their own obstacles) planned in one MuJoCo Warp graph, on Warp's
    CPU device, through the vmapped update: each episode's actions and costs match a lone
    warp planner's on its seed to float32 rounding (warp is not bit-deterministic)."""
    pytest.importorskip("mujoco_warp")
    from mppi_gym.settings import WarpSettings

    seeds = (0, 1)
    worlds = [gym.make(POINT_NAV) for _ in seeds]
    task = worlds[0].unwrapped.task
    mppi = dataclasses.replace(task.mppi, num_samples=K, horizon=T)
    cpu = WarpSettings(device="cpu")
    batch = PLANNERS["mppi"](task, mppi, engine="warp", settings=cpu, episodes=2)
    assert not batch.engine.deterministic and batch.engine.groups == 2
    obs = np.stack([w.reset(seed=s)[0] for w, s in zip(worlds, seeds, strict=True)])
    assert not np.array_equal(task.split_obs(obs[0]).scene, task.split_obs(obs[1]).scene)
    actions = [batch.act_batch(obs), batch.act_batch(obs)]
    for e in range(2):
        lone = PLANNERS["mppi"](task, mppi, engine="warp", settings=cpu)
        for step in range(2):
            np.testing.assert_allclose(actions[step][e], lone.act(obs[e]), rtol=0, atol=1e-4,
                                       err_msg=f"episode {e}, step {step}")
        np.testing.assert_allclose(np.asarray(batch.last_batch[e].costs),
                                   np.asarray(lone.last.costs), rtol=1e-4)
        lone.close()
    # The two episodes planned among their own obstacles: their costs differ.
    assert not np.allclose(np.asarray(batch.last_batch[0].costs),
                           np.asarray(batch.last_batch[1].costs))
    batch.close()
    for w in worlds:
        w.close()


# --------------------------------------------------------------------------- the planner


@pytest.mark.parametrize("kind", ["mppi", "cem", "ps", "annealed", "risk"])
def test_a_batch_plans_each_episode_as_a_lone_planner_does(kind):
    """Three PointNav worlds, planned together for a few steps, act exactly as three lone
    planners on the same seeds (every rule, its state and rounds: CEM's std, annealed
    rounds, risk-aware's sequences x variants)."""
    config = {"num_variants": 4, "eta_min": 1.0, "eta_max": 3.0} if kind == "risk" else {}
    seeds = (0, 1, 2)
    worlds = [gym.make(POINT_NAV) for _ in seeds]
    batch = planner(worlds[0], episodes=3, kind=kind, **config)
    obs = np.stack([w.reset(seed=s)[0] for w, s in zip(worlds, seeds, strict=True)])
    actions = []
    for _ in range(3):
        a = batch.act_batch(obs)
        actions.append(a)
        obs = np.stack([w.step(x)[0] for w, x in zip(worlds, a, strict=True)])
    actions = np.stack(actions, axis=1)  # (E, steps, nu)
    for e, seed in enumerate(seeds):
        world = gym.make(POINT_NAV)
        lone = planner(world, kind=kind, **config)
        o, _ = world.reset(seed=seed)
        for step in range(3):
            a = lone.act(o)
            np.testing.assert_array_equal(actions[e, step], a, err_msg=f"episode {e}")
            o = world.step(a)[0]
        diag = batch.last_batch[e]
        np.testing.assert_array_equal(np.asarray(diag.costs), np.asarray(lone.last.costs))
        # A diagnostic may differ in its last bit (XLA fuses across the episodes' copies).
        assert diag.ess == pytest.approx(lone.last.ess, rel=1e-6)
        assert diag.num_finite == lone.last.num_finite
        np.testing.assert_array_equal(diag.plan, lone.last.plan)
        assert diag.rollouts.qpos.shape == lone.last.rollouts.qpos.shape
        lone.close()
        world.close()
    assert batch.last is None and len(batch.last_batch) == 3
    batch.close()


def test_reset_of_one_episode_starts_it_afresh_with_its_own_noise():
    world = gym.make(POINT_NAV)
    obs, _ = world.reset(seed=4)
    batch = planner(world, episodes=2)
    rows = np.stack([obs, obs])
    batch.act_batch(rows)
    batch.act_batch(rows)
    batch.reset(seed=9, episode=1)
    second = batch.act_batch(rows)
    lone = planner(world)
    lone.reset(seed=9)
    np.testing.assert_array_equal(second[1], lone.act(obs))  # fresh, episode 1's new noise
    kept = planner(world)
    for _ in range(3):
        a = kept.act(obs)
    np.testing.assert_array_equal(second[0], a)  # episode 0 kept its warm start and noise
    # episode_start does what reset(episode=e) does, without a new seed.
    again = batch.act_batch(rows, episode_start=[True, False])
    np.testing.assert_array_equal(again[0], planner(world).act(obs))


def test_an_episode_without_a_finite_rollout_brakes_alone():
    world = gym.make(POINT_NAV)
    obs, _ = world.reset(seed=0)
    batch = planner(world, episodes=2)
    task = batch.task
    bad = obs.copy()
    bad[task.nq:task.nq + task.nv] = 1e12  # every rollout diverges from this state
    with pytest.warns(RuntimeWarning, match="episode 1: every MPPI rollout diverged"):
        actions = batch.act_batch(np.stack([obs, bad]))
    np.testing.assert_array_equal(actions[1], np.zeros(task.nu))
    np.testing.assert_array_equal(actions[0], planner(world).act(obs))
    assert batch.last_batch[1].num_finite == 0 and batch.last_batch[0].num_finite == K


def test_bad_episode_counts_and_batches_are_refused_by_value():
    world = gym.make(POINT_NAV)
    obs, _ = world.reset(seed=0)
    task = world.unwrapped.task
    for bad in (0, -1, True, 2.0, "2"):
        with pytest.raises(ValueError, match=f"episodes must be an int >= 1.*got {bad!r}"):
            PLANNERS["mppi"](task, engine="mujoco", episodes=bad)
    batch = planner(world, episodes=2)
    dim = task.obs_dim
    with pytest.raises(ValueError, match=rf"shape \(3, {dim}\), expected .* \(2, {dim}\)"):
        batch.act_batch(np.stack([obs] * 3))
    with pytest.raises(ValueError, match=rf"shape \(3, {dim}\); .* pass \(2, {dim}\)"):
        batch.predict(np.stack([obs] * 3))
    with pytest.raises(ValueError, match=rf"shape \({dim},\); .*episodes=2"):
        batch.predict(obs)
    with pytest.raises(ValueError, match=r"plans episodes=2 in one call.*act_batch"):
        batch.act(obs)
    nan = np.stack([obs, obs])
    nan[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf in row\(s\) \[1\]"):
        batch.act_batch(nan)
    with pytest.raises(ValueError, match=r"episode_start has shape \(3,\), expected \(2,\)"):
        batch.act_batch(np.stack([obs] * 2), episode_start=[True, False, True])
    with pytest.raises(ValueError, match=r"episode must be an int in 0..1 .*got 2"):
        batch.reset(episode=2)
    batch.close()
    with pytest.raises(RuntimeError, match="closed"):
        batch.act_batch(np.stack([obs] * 2))


def test_a_vector_env_is_planned_in_one_engine_call_per_step():
    """A SyncVectorEnv of E worlds through the SB3 interface: one rollout call per step for
    all E rows, each row's actions those of a lone planner on its world."""
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(POINT_NAV) for _ in range(3)])
    world = gym.make(POINT_NAV)
    agent = mppi_gym.make_agent(world, engine="mujoco", num_samples=K, horizon=T, episodes=3)
    calls = []
    rollout = agent.engine.rollout
    agent.engine.rollout = lambda state, controls: (calls.append(np.shape(state.qpos)),
                                                    rollout(state, controls))[1]
    obs, _ = envs.reset(seed=[5, 6, 7])
    steps = []
    for _ in range(3):
        actions, state = agent.predict(obs, episode_start=None)
        assert state is None and actions.shape == (3, agent.nu)
        steps.append(actions)
        obs, *_ = envs.step(actions)
    assert calls == [(3, agent.task.nq)] * 3  # one engine call per step, all three states
    for e, seed in enumerate((5, 6, 7)):
        alone_world = gym.make(POINT_NAV)
        lone = mppi_gym.make_agent(alone_world, engine="mujoco", num_samples=K, horizon=T)
        o, _ = alone_world.reset(seed=seed)
        for actions in steps:
            a = lone.act(o)
            np.testing.assert_array_equal(actions[e], a)
            o = alone_world.step(a)[0]
    envs.close()


def test_predict_of_one_episode_planner_still_loops_over_rows():
    world = gym.make(POINT_NAV)
    obs, _ = world.reset(seed=0)
    agent = planner(world)
    calls = []
    rollout = agent.engine.rollout
    agent.engine.rollout = lambda s, c: (calls.append(1), rollout(s, c))[1]
    actions, _ = agent.predict(np.stack([obs, obs]))
    assert actions.shape == (2, agent.nu) and len(calls) == 2


# --------------------------------------------------------------------------- evaluation


@pytest.mark.parametrize("env_id, episodes, threads", [(POINT_NAV, 2, 1), (PANDA_PUSH, 3, 3)])
def test_batched_episodes_equal_separate_runs_of_the_same_seeds(env_id, episodes, threads):
    """E worlds in lockstep, episodes of different lengths (a world that ends takes the next
    seed, the last ones idle), stepped on one thread or one per world: every seed's result is
    the one run_episode gives it."""
    seeds = [3, 4, 5, 6, 8]
    make = world_maker(env_id)
    world = make()
    lone = planner(world)
    expected = [comparable(run_episode(world, lone, s)) for s in seeds]
    lengths = [e["steps"] for e in expected]
    assert len(set(lengths)) > 1  # the episodes end at different steps
    batch = planner(world, episodes=episodes)
    order = []
    results = run_episodes_batched(make, batch, seeds, step_threads=threads,
                                   progress=lambda i, r: order.append((i, r.seed)))
    assert [comparable(r) for r in results] == expected
    assert order == list(enumerate(seeds))  # reported in seed order
    assert all(len(r.act_times_s) == r.steps for r in results)


def test_batched_runs_with_more_worlds_than_seeds_and_recorders():
    class Recorder:
        def __init__(self):
            self.events = []

        def on_reset(self, env, obs, info, seed):
            self.events.append(("reset", seed))

        def on_step(self, env, policy, action, obs, reward, info):
            self.events.append(("step", policy.last.num_finite))

        def on_end(self, result):
            self.events.append(("end", result.seed))

    world = gym.make(POINT_NAV)
    batch = planner(world, episodes=3)
    recorders = [Recorder() for _ in range(3)]
    results = run_episodes_batched(world_maker(POINT_NAV), batch, [1, 2], recorders=recorders)
    assert [r.seed for r in results] == [1, 2]
    assert recorders[2].events == []  # the third world idled throughout
    for recorder, result in zip(recorders[:2], results, strict=True):
        assert recorder.events[0] == ("reset", result.seed)
        assert recorder.events[-1] == ("end", result.seed)
        assert recorder.events[1:-1] == [("step", K)] * result.steps


def test_batched_runs_refuse_what_they_cannot_run():
    world = gym.make(POINT_NAV)
    batch = planner(world, episodes=2)
    with pytest.raises(ValueError, match="seeds is empty"):
        run_episodes_batched(POINT_NAV, batch, [])
    with pytest.raises(ValueError, match="recorders has 1 entries, expected one per world"):
        run_episodes_batched(POINT_NAV, batch, [0], recorders=[object()])
    with pytest.raises(TypeError, match="plans several episodes in one call"):
        run_episodes_batched(POINT_NAV, object(), [0])
    with pytest.raises(ValueError, match=r"step_threads must be an int >= 1.*got 0"):
        run_episodes_batched(POINT_NAV, batch, [0], step_threads=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(run_episodes_batched(POINT_NAV, batch, [0],
                                        env_kwargs={"max_episode_steps": 2})) == 1


# --------------------------------------------------------------------------- mppi-gym eval


def eval_run(argv: list[str]) -> int:
    from mppi_gym.cli import main

    try:
        return main(argv)
    except SystemExit as stop:
        return int(stop.code or 0)


EVAL = ["eval", POINT_NAV, "--samples", str(K), "--horizon", str(T), "--engine", "mujoco",
        "--env-kwarg", "max_episode_steps=4", "--episodes", "3"]


def test_eval_batch_episodes_reports_what_one_at_a_time_reports(tmp_path):
    import json

    reports = {}
    for batch in (1, 2):
        out = tmp_path / f"batch{batch}"
        assert eval_run([*EVAL, "--batch-episodes", str(batch), "--out", str(out),
                         "--json"]) == 0
        reports[batch] = json.loads((out / "episodes.json").read_text())
    assert reports[2]["batch_episodes"] == 2 and reports[2]["complete"]

    def results(report: dict) -> list[dict]:
        return [{k: v for k, v in e.items() if not (k.startswith("act_ms")
                                                    or k == "first_act_ms")}
                for e in report["episodes"]]

    assert results(reports[2]) == results(reports[1])
    assert [e["seed"] for e in reports[2]["episodes"]] == [0, 1, 2]
    assert set(reports[2]["files"]) == set(reports[1]["files"])  # the same plots


@pytest.mark.parametrize("extra, message", [
    (["--agent", "random"], "--batch-episodes 2 plans several episodes in one call of a "
                            "sampling planner"),
    (["--video", "1"], "--video records the episodes of one world"),
])
def test_eval_batch_episodes_refuses_what_it_cannot_batch(tmp_path, capsys, extra, message):
    code = eval_run([*EVAL, "--batch-episodes", "2", *extra, "--out", str(tmp_path / "x")])
    assert code == 2
    assert message in capsys.readouterr().err


def test_batched_episodes_at_the_tasks_own_k_equal_separate_runs():
    """At the task's own K and T (PointNav: 256 x 16), where the update's reductions are big
    enough for XLA to split them: a batch must still use the lone planner's own compiled update
    (one graph over all E rounded otherwise, 1e-8 in the returns)."""
    make = world_maker(POINT_NAV)
    world = make()
    task = world.unwrapped.task
    lone = PLANNERS["mppi"](task, engine="mujoco")
    seeds = [0, 1, 2]
    expected = [comparable(run_episode(world, lone, s)) for s in seeds]
    batch = PLANNERS["mppi"](task, engine="mujoco", episodes=3)
    assert [comparable(r) for r in run_episodes_batched(make, batch, seeds)] == expected
    lone.close()
    batch.close()
