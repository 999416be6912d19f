"""Training stable-baselines3 baselines on a task's world, with rl-zoo3's published settings.

:func:`train` builds the algorithm from one entry of rl-zoo3 2.9.2's hyperparameter files
(:data:`ZOO_ENTRIES`; the entry is named in every report), behind ``VecNormalize`` where the
entry normalises, on training episodes drawn from seeds 1 000 000 and up; every ``eval_every``
steps it runs the deterministic policy through the one evaluation loop
(:func:`mppi_gym.evaluation.run_episodes`) on the held-apart seeds 10 000, 10 001, ... (never
the 0-99 of the reported evaluations), keeps the learning curve (success rate = the task's
``is_success``, return in the training reward) and saves the best checkpoint
(:func:`~mppi_gym.agents.baselines.save_checkpoint`: model zip and ``VecNormalize``
statistics, loadable by ``mppi-gym eval --agent sb3:PATH``).

With ``reward="shaped"`` the potential's discount is set to the algorithm's ``gamma``, so that
the shaping keeps the optimal policy (:mod:`mppi_gym.tasks.rewards`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mppi_gym.agents.baselines import (
    METADATA_KEY,
    SB3Policy,
    _sb3,
    algorithm,
    save_checkpoint,
    stats_path,
)
from mppi_gym.agents.sb3_features import FeatureObservation, feature_map
from mppi_gym.agents.sb3_zoo import DEFAULT_ENTRIES, ZOO_ENTRIES, ZooEntry, zoo_entry
from mppi_gym.evaluation import run_episodes

__all__ = ["DEFAULT_ENTRIES", "EVAL_SEED", "REWARD_KWARGS", "TRAIN_SEED", "ZOO_ENTRIES",
           "CurvePoint", "TrainRun", "ZooEntry", "plot_curve", "train", "zoo_entry"]

EVAL_SEED = 10_000  # the learning curve's episodes: seeds 10 000, 10 001, ...
TRAIN_SEED = 1_000_000  # training episodes come from seed TRAIN_SEED + the run's seed on
REWARD_KWARGS = ("reward", "reward_weights")  # the gym.make options train() sets itself


@dataclasses.dataclass(frozen=True)
class CurvePoint:
    """One evaluation of the learning curve on seeds EVAL_SEED, ...: success rate, return
    (in the training reward) and, where the task reports them, the final goal distance (a
    push's: the object's position error) and the steps in contact (means over the episodes)."""

    steps: int
    success_rate: float
    mean_return: float
    std_return: float
    mean_goal_distance: float
    mean_contact_steps: float
    wall_s: float


def _goal_distance(metrics: Mapping[str, Any]) -> float:
    """An episode's final distance to the goal [m]: a reach's or a push's object's, else nan."""
    return float(metrics.get("goal_distance", metrics.get("position_error", math.nan)))


@dataclasses.dataclass
class TrainRun:
    """What a training run did: settings, budget, learning curve and checkpoints.

    ``wall_s`` and ``cpu_s`` (this process's CPU time) cover training and the learning curve's
    evaluations; ``eval_wall_s`` is the evaluations' part.
    """

    env_id: str
    algo: str
    entry: str
    hyperparameters: dict[str, Any]
    reward: str
    env_kwargs: dict[str, Any]  # ``gym.make(env_id, **env_kwargs)``: reward and task options
    timesteps: int
    seed: int
    max_episode_steps: int | None
    features: str | None = None
    n_envs: int = 1
    wall_limit_s: float | None = None
    threads: int = 1  # torch's CPU threads; with 1 the run is deterministic given the seed
    resumed_from: str | None = None  # the checkpoint it went on from (``train(resume=...)``)
    resumed_steps: int = 0  # that checkpoint's steps; ``trained_steps`` counts on from them
    trained_steps: int = 0  # less than ``timesteps`` where the wall limit stopped the run
    wall_s: float = 0.0
    cpu_s: float = 0.0
    eval_wall_s: float = 0.0
    curve: list[CurvePoint] = dataclasses.field(default_factory=list)
    best_steps: int | None = None
    best_path: str | None = None
    last_path: str | None = None

    def record(self) -> dict[str, Any]:
        """The run as JSON-able data."""
        out = dataclasses.asdict(self)
        out["train_steps_per_s"] = ((self.trained_steps - self.resumed_steps)
                                    / (self.wall_s - self.eval_wall_s)
                                    if self.wall_s > self.eval_wall_s else math.nan)
        return out


class _Curve:
    """SB3 callback: the learning curve on held-apart seeds, and the best checkpoint."""

    def __init__(self, run: TrainRun, env: gym.Env, every: int, episodes: int,
                 save: Callable[[str], str], start: float,
                 progress: Callable[[CurvePoint], None] | None, features: Any) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        curve = self

        class Callback(BaseCallback):
            def _on_step(self) -> bool:
                if self.num_timesteps >= curve.next_at:
                    curve.evaluate(self.model)
                    curve.next_at += every
                limit = curve.run.wall_limit_s
                return limit is None or time.perf_counter() - curve.start < limit

        self.callback = Callback()
        self.run, self.env, self.episodes, self.save = run, env, episodes, save
        self.start, self.progress, self.next_at = start, progress, every
        self.features = features
        self.best: tuple[float, float] = (-math.inf, -math.inf)

    def evaluate(self, model: Any) -> None:
        began = time.perf_counter()
        policy = SB3Policy(model, normalizer=model.get_vec_normalize_env(),
                           features=self.features)
        results = run_episodes(self.env, policy, self.episodes, seed=EVAL_SEED)
        returns = np.array([r.episode_return for r in results])
        point = CurvePoint(
            steps=int(model.num_timesteps),
            success_rate=float(np.mean([r.is_success for r in results])),
            mean_return=float(returns.mean()), std_return=float(returns.std()),
            mean_goal_distance=float(np.mean([_goal_distance(r.metrics) for r in results])),
            mean_contact_steps=float(np.mean([r.metrics.get("contact_count", math.nan)
                                              for r in results])),
            wall_s=time.perf_counter() - self.start)
        self.run.curve.append(point)
        if (point.success_rate, point.mean_return) > self.best:
            self.best = (point.success_rate, point.mean_return)
            self.run.best_steps, self.run.best_path = point.steps, self.save("model")
        self.run.eval_wall_s += time.perf_counter() - began
        if self.progress is not None:
            self.progress(point)


def train(env_id: str, algo: str, reward: str, timesteps: int, out: str | os.PathLike[str],
          *, seed: int = 0, entry: str | None = None, overrides: Mapping[str, Any] | None = None,
          eval_every: int = 10_000, eval_episodes: int = 20, shaping_gamma: float | None = None,
          features: str | None = None, n_envs: int = 1, wall_limit_s: float | None = None,
          reward_weights: Mapping[str, float] | None = None,
          env_options: Mapping[str, Any] | None = None,
          resume: str | os.PathLike[str] | None = None,
          progress: Callable[[CurvePoint], None] | None = None,
          threads: int = 1) -> TrainRun:
    """Train ``algo`` on ``env_id`` with ``reward`` ("cost" or "shaped") for ``timesteps``
    steps on ``threads`` CPU threads (default one); checkpoints and the curve go to ``out``.

    Writes ``out/model.zip`` (+ ``model.vecnormalize.pkl``): the checkpoint of the best
    learning-curve point (success rate, then return, on seeds EVAL_SEED, ...), and
    ``out/last.zip`` (+ statistics): the weights at the end.

    Args:
        entry: the rl-zoo3 entry (:func:`zoo_entry`); None: the algorithm's default.
        overrides: constructor arguments over the entry's (reported as such).
        eval_every, eval_episodes: the learning curve's spacing [steps] and episodes.
        shaping_gamma: the shaped reward's potential discount; None: the algorithm's gamma
            (the shaping then keeps the optimal policy); another value adds a term in the
            distance (1: ``-(1 - gamma) w_progress distance`` per step).
        features: the policy's feature map (:mod:`mppi_gym.agents.sb3_features`); None: the
            raw observation.
        n_envs: worlds stepped together (one process, ``DummyVecEnv``). An off-policy
            algorithm makes ``gradient_steps`` updates per vector step, so ``n_envs`` > 1 with
            ``gradient_steps`` 1 trades updates per sample for wall time: on a CPU where an
            update costs ten env steps, that is the cheaper side.
        wall_limit_s: stop training (then evaluate and save as at the end) once this many
            seconds have passed; ``trained_steps`` says how far it got. None: no limit.
        reward_weights: fields of the task's shaped-reward weights over its own (e.g.
            ``{"contact": 10.0}``); recorded in ``env_kwargs``. Only with ``reward="shaped"``.
        env_options: the task's own ``gym.make`` options for every world of the run, its
            evaluations' included (e.g. ``{"start": "B"}``); recorded in ``env_kwargs``. The
            reward is set by ``reward`` and ``reward_weights``, not here.
        resume: a checkpoint of :func:`save_checkpoint` (``model.zip`` or ``last.zip`` of an
            earlier run of the same id, reward and feature map) to go on training:
            its weights, optimiser state and observation statistics are loaded and
            ``timesteps`` more steps are trained (its replay buffer is not saved: a new one
            is filled, with the entry's ``learning_starts`` steps of random actions first).
            The algorithm's settings are the checkpoint's; ``overrides`` and ``entry`` then
            only label the run. Steps count on from the checkpoint's.
        progress: called with every new curve point.
        threads: torch's CPU threads (``torch.set_num_threads``, for this process). With one,
            the same seed gives the same run, bit for bit, in any process on the same
            machine (a seed sweep's Ray workers included); more threads may reorder sums.
    """
    import torch

    if wall_limit_s is not None and not wall_limit_s > 0:
        raise ValueError(f"wall_limit_s must be > 0 seconds or None, got {wall_limit_s!r}")
    if timesteps < 1 or eval_every < 1 or eval_episodes < 1 or n_envs < 1:
        raise ValueError(f"timesteps, eval_every, eval_episodes and n_envs must be >= 1, got "
                         f"{timesteps}, {eval_every}, {eval_episodes}, {n_envs}")
    if not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be a positive int, got {threads!r}")
    torch.set_num_threads(threads)
    zoo = zoo_entry(algo, entry)
    hyper = {**zoo.kwargs, **(overrides or {})}
    options = dict(env_options or {})
    clash = sorted(set(REWARD_KWARGS) & set(options))
    if clash:
        raise ValueError(f"env_options {clash} set the reward: use the reward and "
                         "reward_weights arguments")
    probe = gym.make(env_id, reward=reward, **options)
    weights = probe.unwrapped.reward_weights  # type: ignore[attr-defined]
    fmap = (feature_map(features, probe.unwrapped.task)  # type: ignore[attr-defined]
            if features is not None else None)
    max_steps = probe.spec.max_episode_steps if probe.spec is not None else None
    probe.close()
    gamma = float(hyper.get("gamma", 0.99))  # SB3's default discount
    env_kwargs: dict[str, Any] = {**options, "reward": reward}
    if reward_weights and weights is None:
        raise ValueError(f"reward_weights {dict(reward_weights)} need reward='shaped', got "
                         f"reward={reward!r}")
    if weights is not None:
        names = {f.name for f in dataclasses.fields(weights)} - {"gamma"}
        unknown = set(reward_weights or {}) - names
        if unknown:
            raise ValueError(f"unknown shaped-reward weights {sorted(unknown)} for {env_id}; "
                             f"its weights: {sorted(names)}")
        weights = dataclasses.replace(weights, **dict(reward_weights or {}),
                                      gamma=gamma if shaping_gamma is None else shaping_gamma)
        env_kwargs["reward_weights"] = weights
    _sb3()  # the rl extra's ImportError first
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

    def world() -> gym.Env:
        env = gym.make(env_id, **env_kwargs)
        if features is not None:
            task = getattr(env.unwrapped, "task", None)
            env = FeatureObservation(env, feature_map(features, task))
        return Monitor(env)

    venv: VecEnv = DummyVecEnv([world] * n_envs)
    normalizer = None
    if resume is not None:
        model, venv, normalizer = _resumed(algo, resume, venv, env_id=env_id, reward=reward,
                                           features=features, seed=seed)
        model.learning_starts = model.num_timesteps + int(hyper.get("learning_starts", 100))
    else:
        if zoo.norm_obs or zoo.norm_reward:
            venv = normalizer = VecNormalize(venv, norm_obs=zoo.norm_obs,
                                             norm_reward=zoo.norm_reward, gamma=gamma)
        model = algorithm(algo)("MlpPolicy", venv, seed=seed, device="cpu", verbose=0,
                                **hyper)
    venv.seed(TRAIN_SEED + seed)  # training layouts apart from every evaluation's seeds
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    run = TrainRun(env_id, algo, next(k for k, v in ZOO_ENTRIES.items() if v is zoo),
                   {"source": zoo.source, **hyper, "norm_obs": zoo.norm_obs,
                    "norm_reward": zoo.norm_reward}, reward, env_kwargs, timesteps, seed,
                   max_steps, features, n_envs, wall_limit_s, threads,
                   resumed_from=str(resume) if resume is not None else None,
                   resumed_steps=int(model.num_timesteps) if resume is not None else 0)

    def save(name: str) -> str:
        return str(save_checkpoint(model, folder / name, env_id=env_id, reward=reward,
                                   normalizer=normalizer, features=features))

    eval_env = gym.make(env_id, **env_kwargs)
    start, cpu = time.perf_counter(), time.process_time()
    curve = _Curve(run, eval_env, eval_every, eval_episodes, save, start, progress, fmap)
    curve.next_at += run.resumed_steps
    try:
        model.learn(total_timesteps=timesteps, callback=curve.callback,
                    reset_num_timesteps=resume is None)
        if not run.curve or run.curve[-1].steps != model.num_timesteps:
            curve.evaluate(model)
    finally:
        run.wall_s, run.cpu_s = time.perf_counter() - start, time.process_time() - cpu
        run.trained_steps = int(model.num_timesteps)
        eval_env.close()
        venv.close()
    run.last_path = save("last")
    return run


def _resumed(algo: str, path: str | os.PathLike[str], venv: Any, *, env_id: str, reward: str,
             features: str | None, seed: int) -> tuple[Any, Any, Any]:
    """The model of checkpoint ``path`` on ``venv`` (behind its saved statistics, which go on
    updating), checked to be of ``algo``, ``env_id``, ``reward`` and ``features``:
    (model, the env it trains on, the normaliser or None)."""
    from stable_baselines3.common.vec_env import VecNormalize

    if not Path(path).is_file():
        raise ValueError(f"resume: no checkpoint at {path}")
    model = algorithm(algo).load(path, device="cpu")
    meta = getattr(model, METADATA_KEY, None) or {}
    want = {"env_id": env_id, "reward": reward, "features": features}
    have = {k: meta.get(k) for k in want}
    if have != want:
        raise ValueError(f"resume: {path} was trained with {have}, this run is {want}")
    normalizer = None
    if meta.get("vecnormalize"):
        stats = stats_path(path)
        if not stats.exists():
            raise ValueError(f"resume: {path} was trained on normalised observations, but its "
                             f"statistics {stats} are missing")
        venv = normalizer = VecNormalize.load(str(stats), venv)
        normalizer.training = True
    model.set_env(venv)
    model.set_random_seed(seed)
    return model, venv, normalizer


def plot_curve(runs: Mapping[str, TrainRun | Sequence[CurvePoint]],
               path: str | os.PathLike[str], title: str = "",
               success_label: str | None = None) -> None:
    """Success rate and return against training steps of each run (label -> a run or its
    curve), as PNG; ``success_label``: the success axis's label where the curve's episodes are
    not SB3's (seeds EVAL_SEED+)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = {label: run.curve if isinstance(run, TrainRun) else list(run)
              for label, run in runs.items()}
    fig, (ax_s, ax_r) = plt.subplots(1, 2, figsize=(10, 3.8))
    for label, curve in curves.items():
        steps = [p.steps for p in curve]
        ax_s.plot(steps, [100 * p.success_rate for p in curve], marker=".", label=label)
        ax_r.plot(steps, [p.mean_return for p in curve], marker=".", label=label)
    ax_s.set(xlabel="training steps", ylabel=success_label or f"success [%] (seeds {EVAL_SEED}+)",
             ylim=(-3, 103))
    ax_r.set(xlabel="training steps", ylabel="return (training reward)")
    for ax in (ax_s, ax_r):
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
