"""Agents from a spec string, for the evaluation commands (``mppi-gym eval`` and ``compare``).

    mppi                 MPPI on the world's task (the task's settings, with overrides)
    random               uniform actions from the action box, seeded
    sb3:PATH             a stable-baselines3 model saved with ``model.save`` (the algorithm is
    sb3:ALGO:PATH        read from the file: PPO, A2C, SAC, TD3 or TQC; or named); the
                         ``VecNormalize`` statistics beside it (``NAME.vecnormalize.pkl``) are
                         applied to its observations, and a checkpoint that records its id
                         (``baselines.save_checkpoint``) is refused for another id
    brax:PATH            a Brax PPO policy written by ``mppi_gym.agents.brax_ppo.save_policy``
                         (refused for another id; its feature map rebuilt for the world's task)
    MODULE:CLASS         a sampling planner defined outside the package: a SamplingPlanner
    FILE.py:CLASS        subclass with its Settings, imported from a module on sys.path or
                         loaded from a file (:mod:`mppi_gym.planners.external`); kind
                         ``planner``, labelled by its class name

:func:`parse_agent_spec` checks the text and that a checkpoint exists; :func:`load_agent`
builds the agent for a world and checks that a checkpoint is a policy for its observation and
action sizes. Both raise ``ValueError`` (``ImportError`` for a missing extra) with a message
that names what is wrong, so a command can refuse bad input before the first episode.
Every agent has ``act(obs) -> (nu,)`` and ``reset()``, as :mod:`mppi_gym.evaluation` wants.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mppi_gym.agents.baselines import ALGORITHMS, METADATA_KEY, stats_path
from mppi_gym.planners import PLANNERS, import_planner, is_planner_reference

__all__ = ["AGENT_KINDS", "AgentOptions", "AgentSpec", "LoadedAgent", "RandomPolicy",
           "load_agent", "parse_agent_spec", "parse_agent_specs", "sb3_algorithm"]

PLANNER_KINDS = tuple(PLANNERS)  # mppi, ps, cem, annealed, risk: sampling planners
EXTERNAL_PLANNER = "planner"  # the kind of a planner named as MODULE:CLASS or FILE.py:CLASS
AGENT_KINDS = (*PLANNER_KINDS, "random", "sb3", "brax", EXTERNAL_PLANNER)
SPEC_FORMS = (f"a planner ({', '.join(PLANNER_KINDS)}, or your own as MODULE:CLASS or "
              "FILE.py:CLASS), random, sb3:PATH, sb3:ALGO:PATH or brax:PATH")


@dataclasses.dataclass(frozen=True)
class AgentSpec:
    """One parsed agent spec.

    Attributes:
        kind: one of :data:`AGENT_KINDS`.
        path: the checkpoint (sb3, brax), else None.
        algo: the SB3 algorithm named in the spec, or None (read from the file).
        text: the spec as written.
        label: a short unique name for tables, plots and file names: the kind and the run
            (the checkpoint's folder, beside its training report) or the file's stem; an
            external planner's class name.
    """

    kind: str
    path: Path | None = None
    algo: str | None = None
    text: str = ""
    label: str = ""

    @property
    def planner(self) -> str | None:
        """The planner to build (a registered name or ``MODULE:CLASS``), None for an agent
        that is no sampling planner."""
        if self.kind in PLANNER_KINDS:
            return self.kind
        return self.text if self.kind == EXTERNAL_PLANNER else None

    def qualifiers(self) -> tuple[str, ...]:
        """What ``--planner-setting QUALIFIER.KEY=VALUE`` may call this agent's planner: its
        name; an external one by the spec as written or by its class name."""
        if self.kind == EXTERNAL_PLANNER:
            return (self.text, self.text.rpartition(":")[2])
        return (self.kind,) if self.kind in PLANNER_KINDS else ()


def _checkpoint(text: str, raw: str, suffix: str) -> Path:
    if not raw:
        raise ValueError(f"agent {text!r} names no checkpoint; write it as {SPEC_FORMS}")
    path = Path(raw).expanduser()
    if not path.exists() and suffix and Path(raw + suffix).exists():
        path = Path(raw + suffix)  # SB3's model.save("x") writes x.zip
    if not path.exists():
        raise ValueError(f"agent {text!r}: checkpoint {raw} does not exist")
    if not path.is_file():
        raise ValueError(f"agent {text!r}: checkpoint {raw} is not a file")
    return path


def parse_agent_spec(text: str) -> AgentSpec:
    """``text`` as an :class:`AgentSpec`; a ValueError for an unknown kind, an unknown SB3
    algorithm or a checkpoint that does not exist."""
    text = text.strip()
    kind, sep, rest = text.partition(":")
    if kind not in AGENT_KINDS and is_planner_reference(text):
        # Imported now, so that a wrong class fails while the arguments are read.
        try:
            import_planner(text)
        except ValueError as err:
            raise ValueError(f"agent {err}") from None
        return AgentSpec(EXTERNAL_PLANNER, text=text, label=text.rpartition(":")[2])
    if kind not in AGENT_KINDS or kind == EXTERNAL_PLANNER:
        raise ValueError(f"unknown agent kind {kind!r} in {text!r}; write it as {SPEC_FORMS}")
    if kind in (*PLANNER_KINDS, "random"):
        if sep:
            raise ValueError(f"agent {text!r}: {kind} takes no checkpoint; write it as {kind!r}")
        return AgentSpec(kind, text=text, label=kind)
    algo = None
    if kind == "sb3":
        head, sep2, tail = rest.partition(":")
        if sep2 and head.isidentifier() and not Path(rest).exists():
            if head.upper() not in ALGORITHMS:
                raise ValueError(f"agent {text!r}: unknown SB3 algorithm {head!r}; choose one "
                                 f"of {', '.join(ALGORITHMS)}")
            algo, rest = head.upper(), tail
    path = _checkpoint(text, rest, ".zip" if kind == "sb3" else "")
    return AgentSpec(kind, path, algo, text, label=f"{kind}:{_run_name(kind, path)}")


def _run_name(kind: str, path: Path) -> str:
    """The name tables and plots give a checkpoint: its run's folder where it sits in one
    (beside the report its training script wrote: ``report.json`` for SB3, ``<stem>.json``
    for Brax), since those scripts name every checkpoint alike (``model.zip``); else its stem."""
    report = path.parent / "report.json" if kind == "sb3" else path.with_suffix(".json")
    folder = path.resolve().parent.name
    return folder if report.is_file() and folder else path.stem


def parse_agent_specs(text: str) -> list[AgentSpec]:
    """A comma list of specs (``mppi,sb3:ppo.zip,random``); labels made unique."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise ValueError(f"expected a comma list of agents ({SPEC_FORMS}), got {text!r}")
    if len(set(items)) != len(items):
        raise ValueError(f"agents {text!r} name one agent twice")
    specs, seen = [], set()
    for item in items:
        spec = parse_agent_spec(item)
        label, n = spec.label, 2
        while label in seen:
            label, n = f"{spec.label}#{n}", n + 1
        seen.add(label)
        specs.append(dataclasses.replace(spec, label=label))
    return specs


@dataclasses.dataclass(frozen=True)
class AgentOptions:
    """How to build the agents of one evaluation.

    Attributes:
        engine: MPPI's rollout engine (``auto``, ``mujoco``, ``mjx``, ``warp``).
        num_samples, horizon: MPPI's K and T over the task's (None: the task's).
        engine_options: ``KEY=VALUE`` fields of the engine's settings over the task's.
        planner_settings: ``PLANNER.KEY=VALUE`` fields of a planner's settings, e.g.
            ``cem.elite_fraction=0.2``; an external planner's PLANNER is its class name or
            its spec, ``BestFew.count=3``.
        seed: the run's seed: MPPI's noise and the random agent's draws.
        agents: every agent of the evaluation, so that a setting for another agent's
            external planner is told from a misspelt one.
        episodes: episodes a sampling planner plans together in one engine call (1: one).
    """

    engine: str = "auto"
    num_samples: int | None = None
    horizon: int | None = None
    engine_options: tuple[str, ...] = ()
    planner_settings: tuple[str, ...] = ()
    seed: int = 0
    agents: tuple[AgentSpec, ...] = ()
    episodes: int = 1

    def settings_of(self, spec: AgentSpec) -> tuple[str, ...]:
        """The ``KEY=VALUE`` items of :attr:`planner_settings` that name ``spec``'s planner;
        a ValueError for an item that names no planner or an unknown one."""
        own = spec.qualifiers()
        known = {*PLANNERS, *own, *(q for a in self.agents for q in a.qualifiers())}
        mine = []
        for item in self.planner_settings:
            # The longest qualifier that prefixes the item: a spec such as pkg.mod:Cls holds
            # dots of its own, so the item cannot just be split at its first one.
            names = [q for q in known if item.startswith(q + ".")]
            if not names:
                raise ValueError(f"planner setting {item!r} must be PLANNER.KEY=VALUE with "
                                 f"PLANNER one of {', '.join(sorted(known))}, e.g. "
                                 "cem.elite_fraction=0.2")
            name = max(names, key=len)
            if name in own:
                mine.append(item[len(name) + 1:])
        return tuple(mine)


class RandomPolicy:
    """Uniform actions from a Box action space; the i-th episode (i-th ``reset``) draws from
    ``default_rng([seed, i])``, so a run is reproducible and every agent's episode i alike."""

    def __init__(self, space: gym.spaces.Space, seed: int = 0) -> None:
        if not isinstance(space, gym.spaces.Box):
            raise TypeError(f"RandomPolicy needs a Box action space, got {space}")
        self.low, self.high = np.asarray(space.low), np.asarray(space.high)
        self.seed = seed
        self._episodes = 0
        self._rng = np.random.default_rng([seed, 0])

    def reset(self, seed: int | None = None) -> None:
        """Start the next episode's draws (from ``seed`` where given)."""
        self._rng = np.random.default_rng(seed if seed is not None
                                          else [self.seed, self._episodes])
        self._episodes += 1

    def start_episode(self, index: int) -> None:
        """Make the next ``reset()`` start the draws of episode ``index`` of a sequential run,
        so that a worker given that one episode (:mod:`mppi_gym.cluster`) draws what the
        sequential loop would."""
        self._episodes = index

    def act(self, obs: Any) -> np.ndarray:
        """(nu,) action, whatever the observation."""
        return self._rng.uniform(self.low, self.high).astype(np.float32)


@dataclasses.dataclass
class LoadedAgent:
    """An agent built from a spec, and what a report says of it (``settings``, JSON-able)."""

    spec: AgentSpec
    policy: Any
    settings: dict[str, Any]

    def close(self) -> None:
        close = getattr(self.policy, "close", None)
        if close is not None:
            close()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_shapes(spec: AgentSpec, obs: tuple[int, ...] | None, act: tuple[int, ...] | None,
                  env: gym.Env) -> None:
    """A ValueError unless the checkpoint's observation and action shapes are ``env``'s."""
    want_obs, want_act = env.observation_space.shape or (), env.action_space.shape or ()
    obs, act = tuple(obs or ()), tuple(act or ())
    if obs != tuple(want_obs) or act != tuple(want_act):
        env_id = env.spec.id if env.spec is not None else "this env"
        raise ValueError(f"agent {spec.text!r} is not a policy for {env_id}: it takes "
                         f"observations {tuple(obs)} and gives actions {tuple(act)}, the env has "
                         f"{tuple(want_obs)} and {tuple(want_act)}")


def sb3_algorithm(data: dict[str, Any]) -> str | None:
    """Which SB3 algorithm saved ``data`` (the zip's ``data`` record), by the fields only that
    algorithm saves; None if it cannot be told."""
    if "top_quantiles_to_drop_per_net" in data:
        return "TQC"
    if "policy_delay" in data:
        return "TD3"
    if "target_entropy" in data:
        return "SAC"
    if "clip_range" in data:
        return "PPO"
    if "rollout_buffer_class" in data or "normalize_advantage" in data:
        return "A2C"
    return None


def _load_sb3(spec: AgentSpec, env: gym.Env) -> LoadedAgent:
    from mppi_gym.agents.baselines import SB3Policy, _sb3

    _sb3()  # ImportError naming the rl extra where stable-baselines3 is missing
    from stable_baselines3.common.save_util import load_from_zip_file

    assert spec.path is not None
    try:
        data, _, _ = load_from_zip_file(spec.path, device="cpu", load_data=True)
    except Exception as err:  # SB3 raises what the zip and pickle layers raise
        raise ValueError(f"agent {spec.text!r}: {spec.path} is not a stable-baselines3 model "
                         f"({type(err).__name__}: {err})") from None
    if not isinstance(data, dict) or "observation_space" not in data:
        raise ValueError(f"agent {spec.text!r}: {spec.path} holds no stable-baselines3 model")
    trained = data.get(METADATA_KEY) or {}
    trained_on = trained.get("env_id") if isinstance(trained, dict) else None
    env_id = env.spec.id if env.spec is not None else None
    if trained_on is not None and env_id is not None and trained_on != env_id:
        raise ValueError(f"agent {spec.text!r} was trained on {trained_on}, not on {env_id}; "
                         f"evaluate it on {trained_on}")
    features = None
    if isinstance(trained, dict) and trained.get("features"):
        from mppi_gym.agents.sb3_features import feature_map

        task = getattr(env.unwrapped, "task", None)
        try:
            features = feature_map(trained["features"], task)
        except ValueError as err:
            raise ValueError(f"agent {spec.text!r}: {err}") from None
        if tuple(data["observation_space"].shape) != (features.dim,):
            raise ValueError(f"agent {spec.text!r} takes {data['observation_space'].shape} "
                             f"inputs, its feature map {features.name!r} gives ({features.dim},)")
        _check_shapes(spec, (features.obs_dim,), data["action_space"].shape, env)
    else:
        _check_shapes(spec, data["observation_space"].shape, data["action_space"].shape, env)
    algo = spec.algo or sb3_algorithm(data)
    if algo is None:
        raise ValueError(f"agent {spec.text!r}: cannot tell which algorithm saved {spec.path}; "
                         f"name it, e.g. sb3:PPO:{spec.path}")
    try:
        policy = SB3Policy.load(str(spec.path), algo=algo, features=features)
    except ValueError as err:  # statistics missing, or not the policy's
        raise ValueError(f"agent {spec.text!r}: {err}") from None
    stats = stats_path(spec.path)
    return LoadedAgent(spec, policy, {
        "algorithm": algo, "path": str(spec.path.resolve()), "sha256": _sha256(spec.path),
        "num_timesteps": int(getattr(policy.model, "num_timesteps", 0)),
        "deterministic": policy.deterministic, "trained_on": trained_on,
        "trained_reward": trained.get("reward") if isinstance(trained, dict) else None,
        "features": features.name if features is not None else None,
        "vecnormalize": ({"path": str(stats.resolve()), "sha256": _sha256(stats)}
                         if policy.normalizer is not None else None)})


def _load_brax(spec: AgentSpec, env: gym.Env) -> LoadedAgent:
    from mppi_gym.agents.brax_policy import load_policy

    assert spec.path is not None
    try:  # refuses another id's checkpoint; its feature map is rebuilt for env's task
        policy = load_policy(spec.path, env=env)
    except ValueError as err:
        raise ValueError(f"agent {spec.text!r}: {err}") from None
    ckpt = policy.checkpoint
    assert ckpt is not None
    _check_shapes(spec, (ckpt.obs_size,), np.shape(ckpt.action_low), env)
    return LoadedAgent(spec, policy, {
        "path": str(spec.path.resolve()), "sha256": _sha256(spec.path),
        "trained_on": ckpt.env_id, "trained_reward": ckpt.reward, "features": ckpt.features,
        "policy_hidden_layer_sizes": list(ckpt.policy_hidden_layer_sizes),
        "normalize_observations": ckpt.normalize_observations})


def _load_planner(spec: AgentSpec, env: gym.Env, options: AgentOptions) -> LoadedAgent:
    from mppi_gym.envs.builder import build_planner

    task = getattr(env.unwrapped, "task", None)
    if task is None:
        raise ValueError(f"agent {spec.kind!r} needs an mppi_gym world (with a task), got "
                         f"{env!r}")
    assert spec.planner is not None
    agent = build_planner(task, planner=spec.planner,
                          planner_settings=options.settings_of(spec),
                          engine=options.engine, engine_options=options.engine_options,
                          num_samples=options.num_samples, horizon=options.horizon,
                          seed=options.seed, episodes=options.episodes)
    rule: Any = agent.planner_settings
    engine_settings: Any = agent.engine.settings  # a frozen dataclass of that engine
    planner: dict[str, Any] = {"name": spec.planner, "settings": dataclasses.asdict(rule)}
    if spec.kind == EXTERNAL_PLANNER:  # which code planned: its class and its source file
        cls = type(agent)
        source = inspect.getsourcefile(cls)
        planner.update({"class": cls.__qualname__, "class_name": cls.name, "source": (
            {"path": str(Path(source).resolve()), "sha256": _sha256(Path(source))}
            if source is not None else None)})
    return LoadedAgent(spec, agent, {
        "planner": planner,
        "engine": agent.engine_name, "engine_settings": dataclasses.asdict(engine_settings),
        "config": dataclasses.asdict(agent.config),
        "planner_randomization": dataclasses.asdict(agent.randomization)})


def load_agent(spec: AgentSpec, env: gym.Env, options: AgentOptions | None = None) -> LoadedAgent:
    """The agent ``spec`` names, for the world ``env``.

    Raises:
        ValueError: a checkpoint that is not a policy (or not one for ``env``'s observation and
            action sizes), bad MPPI options.
        ImportError: the extra an agent needs is not installed (``rl``, ``brax``, ``gpu``).
    """
    options = options or AgentOptions()
    if spec.planner is not None:
        return _load_planner(spec, env, options)
    if spec.kind == "random":
        return LoadedAgent(spec, RandomPolicy(env.action_space, options.seed),
                           {"seed": options.seed, "actions": "uniform over the action box"})
    if spec.kind == "sb3":
        return _load_sb3(spec, env)
    if spec.kind == "brax":
        return _load_brax(spec, env)
    raise ValueError(f"unknown agent kind {spec.kind!r}; write it as {SPEC_FORMS}")
