"""``mppi-gym eval`` and ``compare``: agent specs, the report, plots and videos, the progress
bar, and bad input refused before any episode runs.

Everything runs PointNav with episodes cut to a few steps and a tiny planner: what the commands
write, not how well the agents do.
"""

from __future__ import annotations

import ctypes.util
import dataclasses
import io
import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mppi_gym  # noqa: F401 - registers the ids
from mppi_gym.cli import main
from mppi_gym.evaluate.commands import progress_enabled
from mppi_gym.evaluate.loading import (
    AgentOptions,
    RandomPolicy,
    load_agent,
    parse_agent_spec,
    parse_agent_specs,
    sb3_algorithm,
)
from mppi_gym.evaluate.trace import TraceRecorder
from mppi_gym.evaluation import run_episode, run_episodes

ENV = "mppi_gym/PointNav-v0"
STEPS = 8
SHORT = ["--env-kwarg", f"max_episode_steps={STEPS}"]
SMALL_MPPI = ["--samples", "16", "--horizon", "4", "--engine", "mujoco"]
PLOTS = {"success.png", "paths.png", "costs.png"}


def run(argv: list[str]) -> int:
    """``main(argv)``'s exit status, argparse's own exits included."""
    try:
        return main(argv)
    except SystemExit as stop:
        return int(stop.code or 0)


def read_png(path: Path) -> np.ndarray:
    import imageio.v2 as imageio

    return np.asarray(imageio.imread(path))


def assert_plot(path: Path) -> np.ndarray:
    """A PNG that decodes to a picture with something drawn on it; returns (H, W, 3)."""
    image = read_png(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100, image.shape
    rgb = image[..., :3].astype(int)
    drawn = (rgb < 200).any(axis=-1).mean()  # axes, text, lines on a white page
    assert rgb.std() > 5.0 and drawn > 0.01, f"{path.name} is blank"
    return rgb


def assert_obstacles_drawn(path: Path) -> None:
    rgb = assert_plot(path)
    red = (rgb[..., 0] > 180) & (rgb[..., 1] < 140) & (rgb[..., 2] < 140)
    assert red.mean() > 0.005, "no obstacles in the paths plot"


@pytest.fixture(scope="module")
def sb3_models(tmp_path_factory) -> dict[str, Path]:
    """A PPO trained ~200 steps on PointNav, an untrained SAC on it, and a PPO for Pendulum
    (observations (3,), not PointNav's (23,))."""
    sb3 = pytest.importorskip("stable_baselines3")
    folder = tmp_path_factory.mktemp("sb3")
    env = gym.make(ENV, max_episode_steps=STEPS)
    ppo = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    ppo.learn(total_timesteps=192)
    ppo.save(folder / "ppo")
    sb3.SAC("MlpPolicy", env, buffer_size=10, seed=0, device="cpu").save(folder / "sac.zip")
    other = gym.make("Pendulum-v1")
    sb3.PPO("MlpPolicy", other, n_steps=64, device="cpu").save(folder / "pendulum.zip")
    env.close()
    other.close()
    return {"ppo": folder / "ppo.zip", "sac": folder / "sac.zip",
            "pendulum": folder / "pendulum.zip"}


def brax_checkpoint(folder: Path, obs_size: int) -> Path:
    # importorskip skips a missing module (ModuleNotFoundError), not the ImportError with
    # install advice that mppi_gym.agents.brax_ppo raises without brax: ask for brax itself.
    pytest.importorskip("brax", reason="the brax extra is not installed")
    brax_ppo = pytest.importorskip("mppi_gym.agents.brax_ppo")
    space = gym.make(ENV).action_space
    ckpt = brax_ppo.initial_checkpoint(ENV, obs_size, space.low, space.high, hidden=(8,))
    path = folder / f"brax_{obs_size}.npz"
    brax_ppo.save_policy(brax_ppo.policy_from_checkpoint(ckpt), path)
    return path


class FakeTTY(io.StringIO):
    """stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def osmesa(monkeypatch) -> None:
    """Render with OSMesa in this process (Gymnasium reads MUJOCO_GL at the first frame)."""
    if ctypes.util.find_library("OSMesa") is None:
        pytest.skip("libOSMesa is not installed (apt-get install libosmesa6)")
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setenv("PYOPENGL_PLATFORM", "osmesa")


# --------------------------------------------------------------------------- agent specs


def test_agent_specs_parse_and_name_what_is_wrong(tmp_path):
    zipped = tmp_path / "ppo_point.zip"
    zipped.write_bytes(b"")
    assert parse_agent_spec("mppi").kind == "mppi"
    assert parse_agent_spec("random").label == "random"
    spec = parse_agent_spec(f"sb3:{tmp_path / 'ppo_point'}")  # SB3's save("x") wrote x.zip
    assert (spec.kind, spec.path, spec.algo, spec.label) == ("sb3", zipped, None, "sb3:ppo_point")
    assert parse_agent_spec(f"sb3:sac:{zipped}").algo == "SAC"
    assert parse_agent_spec(f"brax:{zipped}").path == zipped
    for text, message in [("dqn", "unknown agent kind 'dqn'"), ("sb3:", "names no checkpoint"),
                          (f"sb3:{tmp_path}/nope.zip", "does not exist"),
                          (f"sb3:DQN:{zipped}", "unknown SB3 algorithm 'DQN'"),
                          ("mppi:x", "takes no checkpoint"), (f"brax:{tmp_path}", "not a file")]:
        with pytest.raises(ValueError, match=message):
            parse_agent_spec(text)
    (tmp_path / "b").mkdir()
    other = tmp_path / "b" / "ppo_point.zip"
    other.write_bytes(b"")
    labels = [s.label for s in parse_agent_specs(f"mppi, sb3:{zipped},sb3:{other}")]
    assert labels == ["mppi", "sb3:ppo_point", "sb3:ppo_point#2"]
    with pytest.raises(ValueError, match="twice"):
        parse_agent_specs("random,random")


def test_checkpoints_of_training_runs_are_labelled_by_their_run(tmp_path):
    # train_sb3.py writes RUN/model.zip beside RUN/report.json, train_brax.py RUN/X.npz beside
    # RUN/X.json: every SB3 run's file is model.zip, so the run names the agent in plots.
    for run, name, report in [("sac_a", "model.zip", "report.json"),
                              ("sac_b", "model.zip", "report.json"),
                              ("ppo_c", "brax_ppo.npz", "brax_ppo.json")]:
        (tmp_path / run).mkdir()
        (tmp_path / run / name).write_bytes(b"")
        (tmp_path / run / report).write_text("{}")
    (tmp_path / "loose").mkdir()
    (tmp_path / "loose" / "model.zip").write_bytes(b"")  # no report: not a run's folder
    specs = parse_agent_specs(f"sb3:{tmp_path}/sac_a/model.zip,sb3:{tmp_path}/sac_b/model.zip,"
                              f"brax:{tmp_path}/ppo_c/brax_ppo.npz,sb3:{tmp_path}/loose/model.zip")
    assert [s.label for s in specs] == ["sb3:sac_a", "sb3:sac_b", "brax:ppo_c", "sb3:model"]


def test_sb3_algorithm_comes_from_the_saved_file(sb3_models):
    from stable_baselines3.common.save_util import load_from_zip_file

    for name, algo in (("ppo", "PPO"), ("sac", "SAC")):
        data, _, _ = load_from_zip_file(sb3_models[name], device="cpu")
        assert sb3_algorithm(data) == algo
    env = gym.make(ENV)
    loaded = load_agent(parse_agent_spec(f"sb3:{sb3_models['sac']}"), env)
    assert loaded.settings["algorithm"] == "SAC" and len(loaded.settings["sha256"]) == 64
    assert loaded.policy.act(env.reset(seed=0)[0]).shape == (3,)
    env.close()


def test_random_policy_is_seeded_per_episode():
    space = gym.make(ENV).action_space
    a, b = RandomPolicy(space, seed=5), RandomPolicy(space, seed=5)
    first = []
    for policy in (a, b):
        policy.reset()
        first.append(np.stack([policy.act(None) for _ in range(4)]))
    np.testing.assert_array_equal(first[0], first[1])
    a.reset()  # episode 1 draws other actions than episode 0
    assert not np.array_equal(a.act(None), first[0][0])
    assert np.all(first[0] >= space.low) and np.all(first[0] <= space.high)


def test_brax_checkpoint_round_trip_acts_alike(tmp_path):
    path = brax_checkpoint(tmp_path, 23)  # skips where brax is not installed
    from mppi_gym.agents.brax_ppo import load_policy

    env = gym.make(ENV)
    obs = env.reset(seed=1)[0]
    loaded = load_agent(parse_agent_spec(f"brax:{path}"), env)
    assert loaded.settings["trained_on"] == ENV
    np.testing.assert_array_equal(loaded.policy.act(obs), load_policy(path).act(obs))
    path.write_bytes(b"not an npz")
    with pytest.raises(ValueError, match="not a Brax policy checkpoint"):
        load_agent(parse_agent_spec(f"brax:{path}"), env)
    env.close()


# --------------------------------------------------------------------------- the recorder


def test_control_effort_is_the_mean_squared_fraction_of_the_applied_limit():
    from gymnasium.spaces import Box

    from mppi_gym.evaluate.trace import control_effort

    box = Box(np.array([-2.0, -1.0]), np.array([2.0, 3.0]))
    # clipped to the box first (-4 -> -2); scaled by max(|low|, |high|): 2 and 3
    assert control_effort(box, np.array([1.0, -4.0])) == pytest.approx((0.25 + 1 / 9) / 2)
    assert control_effort(box, np.array([-4.0, 3.0])) == pytest.approx(1.0)
    assert control_effort(box, np.zeros(2)) == 0.0


def test_recorded_ess_is_one_over_the_sum_of_squared_weights():
    class WithWeights(TraceRecorder):
        """Also keeps the agent's weights of every step."""

        def __init__(self) -> None:
            super().__init__()
            self.weights: list[np.ndarray] = []

        def on_step(self, env, policy, action, obs, reward, info):
            super().on_step(env, policy, action, obs, reward, info)
            self.weights.append(np.asarray(policy.last.weights, dtype=float))

    env = gym.make(ENV, max_episode_steps=STEPS)
    agent = load_agent(parse_agent_spec("mppi"), env,
                       AgentOptions(engine="mujoco", num_samples=16, horizon=4)).policy
    recorder = WithWeights()
    result = run_episode(env, agent, 0, recorder)
    (trace,) = recorder.traces
    ess = np.asarray(trace.diagnostics["ess"])
    expected = [1.0 / np.sum(w**2) for w in recorder.weights]
    assert len(ess) == result.steps == len(expected)
    np.testing.assert_allclose(ess, expected, rtol=1e-5)
    assert np.all(ess > 1.0) and np.all(ess < 16)  # not one sample, not all alike
    assert len(trace.diagnostics["beta"]) == result.steps and trace.diagnostics["eta"][0] > 0
    path = trace.path("robot_pos")
    assert path.shape == (result.steps + 1, 3) and np.linalg.norm(path[-1] - path[0]) > 0
    assert set(trace.costs) == {"goal", "collision"} and trace.goal is not None
    assert sum(fp.role == "obstacle" for fp in trace.scene) == 5  # PointNav's five cylinders
    agent.close()
    env.close()


# --------------------------------------------------------------------------- the commands


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # the ffmpeg that reads it back
def test_eval_random_writes_report_plots_and_a_video(tmp_path, monkeypatch, capsys):
    osmesa(monkeypatch)
    out = tmp_path / "random"
    argv = ["eval", ENV, "--agent", "random", "--episodes", "2", "--seed", "3", *SHORT,
            "--env-kwarg", "width=96", "--env-kwarg", "height=64", "--video", "1",
            "--out", str(out), "--json"]
    terminal = FakeTTY()
    monkeypatch.setattr("sys.stderr", terminal)
    assert run(argv) == 0
    assert terminal.getvalue() == ""  # no progress bar under --json, even on a terminal
    summary = json.loads(capsys.readouterr().out)  # stdout is the JSON summary alone
    assert summary["summaries"]["random"]["episodes"] == 2 and summary["complete"] is True
    report = json.loads((out / "episodes.json").read_text())
    assert report["command"].startswith(f"mppi-gym eval {ENV} --agent random")
    assert report["complete"] is True and report["machine"]["cores"] >= 1 and report["date"]
    (agent,) = report["agents"]
    assert agent["spec"] == "random" and agent["settings"]["seed"] == 3
    assert agent["summary"]["episodes"] == 2 and "p99" in agent["summary"]["act_ms"]
    episodes = report["episodes"]
    assert [e["seed"] for e in episodes] == [3, 4] and [e["steps"] for e in episodes] == [STEPS] * 2
    assert set(episodes[0]) == set(episodes[1]) and episodes[0]["agent"] == "random"
    assert episodes[0]["video"] == "videos/random_seed3.mp4" and episodes[1]["video"] is None
    assert all(0.0 < e["control_effort"] <= 1.0 for e in episodes)  # random: about 1/3
    assert set(report["files"]) >= PLOTS
    for name in PLOTS:
        assert_plot(out / name)
    assert_obstacles_drawn(out / "paths.png")

    import imageio.v2 as imageio

    with imageio.get_reader(out / "videos" / "random_seed3.mp4") as reader:
        frames = np.stack(list(reader.iter_data()))  # len(reader) is inf for ffmpeg
    assert frames.shape == (STEPS + 1, 64, 96, 3)  # the reset, then every step
    assert frames.std(axis=(1, 2, 3)).min() > 5.0  # a scene in every frame
    assert np.abs(frames[-1].astype(int) - frames[0]).max() > 30  # the robot moved
    g = frames[0].astype(int)
    assert np.any((g[..., 1] > g[..., 0] + 50) & (g[..., 1] > g[..., 2] + 50))  # the goal


def test_an_episodes_first_act_is_recorded_apart(tmp_path):
    from mppi_gym.evaluate.commands import episode_record
    from mppi_gym.evaluation import EpisodeResult

    # The first act of a run holds the JIT compilation: kept on its own, not only in a p99.
    result = EpisodeResult(seed=0, steps=4, is_success=False, episode_return=0.0, metrics={},
                           act_times_s=[0.3, 0.010, 0.012, 0.011])
    record = episode_record("mppi", result, 0.1, None, tmp_path)
    assert record["first_act_ms"] == pytest.approx(300.0)
    assert record["act_ms_p50"] == pytest.approx(11.5)
    empty = dataclasses.replace(result, steps=0, act_times_s=[])
    assert episode_record("mppi", empty, 0.1, None, tmp_path)["first_act_ms"] is None


def test_eval_mppi_plots_the_planner(tmp_path, capsys):
    out = tmp_path / "mppi"
    assert run(["eval", ENV, *SMALL_MPPI, "--episodes", "1", *SHORT, "--out", str(out)]) == 0
    report = json.loads((out / "episodes.json").read_text())
    (agent,) = report["agents"]
    assert agent["spec"] == "mppi" and agent["settings"]["engine"] == "mujoco"
    assert agent["settings"]["config"]["num_samples"] == 16
    assert agent["settings"]["config"]["horizon"] == 4
    assert set(report["files"]) == PLOTS | {"mppi.png"}
    for name in report["files"]:
        assert_plot(out / name)


def test_compare_runs_every_agent_on_the_same_seeds(tmp_path, sb3_models, capsys):
    from mppi_gym.agents.baselines import SB3Policy

    brax = brax_checkpoint(tmp_path, 23)
    out = tmp_path / "cmp"
    agents = f"random,sb3:{sb3_models['ppo']},brax:{brax}"
    assert run(["compare", ENV, "--agents", agents, "--episodes", "2", *SHORT,
                "--out", str(out)]) == 0
    header = capsys.readouterr().out.strip().splitlines()[1].split()
    assert header == ["random", "sb3:ppo", f"brax:{brax.stem}"]  # side by side
    report = json.loads((out / "episodes.json").read_text())
    episodes = report["episodes"]
    assert [(e["agent"], e["seed"]) for e in episodes] == [
        (label, seed) for label in header for seed in (0, 1)]
    assert all(set(e) == set(episodes[0]) for e in episodes)  # one schema for every agent
    assert [a["kind"] for a in report["agents"]] == ["random", "sb3", "brax"]
    # The same episodes as the evaluation loop gives that policy on seeds 0 and 1.
    alone = run_episodes(ENV, SB3Policy.load(str(sb3_models["ppo"])), 2, 0,
                         env_kwargs={"max_episode_steps": STEPS})
    assert [e["return"] for e in episodes if e["agent"] == "sb3:ppo"] == pytest.approx(
        [r.episode_return for r in alone])
    assert_plot(out / "success.png")
    assert read_png(out / "paths.png").shape[0] > 2 * read_png(out / "costs.png").shape[0]


# --------------------------------------------------------------------------- progress


def test_progress_bar_on_a_terminal_and_the_summary_table(tmp_path, monkeypatch, capsys):
    master, slave = os.openpty()
    with os.fdopen(slave, "w") as terminal:
        assert progress_enabled(terminal, json_output=False)
        assert not progress_enabled(terminal, json_output=True)
    os.close(master)
    assert not progress_enabled(io.StringIO(), json_output=False)

    tty = FakeTTY()
    monkeypatch.setattr("sys.stderr", tty)
    argv = ["eval", ENV, "--agent", "random", "--episodes", "2", *SHORT, "--out", str(tmp_path)]
    assert run(argv) == 0
    assert "2/2" in tty.getvalue() and "\r" in tty.getvalue()  # tqdm's bar, redrawn in place
    table = capsys.readouterr().out
    for row in ("success rate", "return", "cost_goal", "min_clearance", "act time p50 [ms]",
                "act time p95 [ms]", "act time p99 [ms]"):
        assert f"\n{row} " in table, row
    assert "0/2 (0.0 %)" in table and "±" in table


# --------------------------------------------------------------------------- bad input


@pytest.fixture
def no_episodes(monkeypatch):
    import mppi_gym.evaluation

    def never(*args, **kwargs):
        raise AssertionError("an episode ran")

    monkeypatch.setattr(mppi_gym.evaluation, "run_episode", never)


@pytest.mark.parametrize("case", ["kind", "missing", "sb3 obs", "brax obs", "episodes", "out",
                                  "read-only out", "mppi flags"])
def test_bad_input_is_one_line_before_any_episode(case, tmp_path, sb3_models, no_episodes,
                                                  capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    if case == "read-only out" and os.access(locked, os.W_OK):
        pytest.skip("this user (root) may write into a read-only folder")
    args, message = {
        "kind": (["--agent", "dqn"], "unknown agent kind 'dqn'"),
        "missing": (["--agent", f"sb3:{tmp_path}/none.zip"], "does not exist"),
        "sb3 obs": (["--agent", f"sb3:{sb3_models['pendulum']}"],
                    f"is not a policy for {ENV}: it takes observations (3,)"),
        "brax obs": (["--agent", f"brax:{brax_checkpoint(tmp_path, 5)}"],
                     f"is not a policy for {ENV}: it takes observations (5,)"),
        "episodes": (["--episodes", "0"], "--episodes: must be >= 1"),
        "out": (["--out", str(blocker / "sub")], "is a file, not a directory"),
        "read-only out": (["--out", str(locked / "sub")], "is not writable"),
        "mppi flags": (["--agent", "random", "--samples", "8"], "no agent is one (mppi, ps"),
    }[case]
    out = [] if case.endswith("out") else ["--out", str(tmp_path / "out")]
    assert run(["eval", ENV, *SHORT, *out, *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not (tmp_path / "out" / "episodes.json").exists()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_an_out_folder_nothing_can_be_made_in_is_refused_even_for_root(no_episodes, capsys):
    # os.access says root may write into /proc; making the folder there fails for everyone.
    assert run(["eval", ENV, "--agent", "random", *SHORT, "--out", "/proc/eval_out"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: argument --out: --out /proc/eval_out: "
                                               "cannot write "), err
    assert "directory /proc is not writable" in err[0]


def test_ctrl_c_keeps_the_finished_episodes(tmp_path, monkeypatch, capsys):
    import mppi_gym.evaluation

    real, calls = mppi_gym.evaluation.run_episode, []

    def second_interrupted(env, policy, seed, recorder=None):
        calls.append(seed)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(env, policy, seed, recorder)

    monkeypatch.setattr(mppi_gym.evaluation, "run_episode", second_interrupted)
    out = tmp_path / "stopped"
    assert run(["eval", ENV, "--agent", "random", "--episodes", "3", *SHORT,
                "--out", str(out)]) == 130
    report = json.loads((out / "episodes.json").read_text())
    assert report["complete"] is False and report["stopped"] == "KeyboardInterrupt"
    assert [e["seed"] for e in report["episodes"]] == [0]
    assert report["agents"][0]["summary"]["episodes"] == 1
    assert set(report["files"]) == PLOTS  # drawn from the episode that finished
    assert "holds the finished episodes" in capsys.readouterr().err
