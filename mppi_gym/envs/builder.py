"""One way to build a world and a sampling planner for it from a command's options.

Every command that plans (``run``, ``serve``, ``view``, ``eval``/``compare``, ``soak``,
``profile``, ``bench --agent``, ``reproduce``) and :func:`~mppi_gym.envs.registry.make_agent`
build through here, so that an option means the same thing everywhere:

- :func:`build_planner`: a planner over a task (the world's, shared, or one without a world),
  the task's settings with the options over them.
- :func:`make_world`: ``gym.make`` the id and draw its first episode once (so that an option
  checked only when an episode is drawn fails before any planner is built).
- :func:`build_world_and_planner`: :func:`make_world`, then :func:`build_planner` over the
  world's task. Each stage's failure is a :class:`BuildError`
  that names the stage, for a command to print as one line.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import gymnasium as gym

    from mppi_gym.planners.base import SamplingPlanner
    from mppi_gym.tasks.base import Task

__all__ = ["BuildError", "build_planner", "build_world_and_planner", "make_world"]


class BuildError(ValueError):
    """A world or planner that could not be built from the options; the message names the
    option or stage at fault."""


def build_planner(task: Task, *, planner: str = "mppi", planner_settings: Sequence[str] = (),
                  engine: str = "auto", engine_settings: Any = None,
                  engine_options: Sequence[str] = (), config: Any = None,
                  num_samples: int | None = None, horizon: int | None = None,
                  seed: int | None = None,
                  tune_engine_settings: Callable[[Task, str, Any], Any] | None = None,
                  episodes: int = 1) -> SamplingPlanner:
    """The sampling planner ``planner`` over ``task``.

    Args:
        task: the task it plans for (a world's task is shared, not copied).
        planner: a name of :data:`mppi_gym.planners.PLANNERS`; ``mppi`` is
            :class:`~mppi_gym.agents.mppi.MPPIAgent`.
        planner_settings: ``KEY=VALUE`` fields of that planner's settings.
        engine: ``auto`` (warp on a CUDA GPU, else mujoco), ``mujoco``, ``mjx`` or ``warp``.
        engine_settings: that engine's settings; None: the task's own for it.
        engine_options: ``KEY=VALUE`` fields over ``engine_settings``.
        config: the :class:`~mppi_gym.settings.MPPIConfig` (None: the task's), with
            ``num_samples`` (K), ``horizon`` (T) and ``seed`` over it where given.
        tune_engine_settings: ``f(task, engine, settings) -> settings``, applied last (e.g.
            the real-time loop's rollout budget, which follows the task's control rate).
        episodes: E episodes planned together in one engine call (``act_batch``; engines
            that support it: mujoco); 1: one episode, ``act``.

    Raises:
        ValueError, TypeError: a bad option (unknown field, bad value, unknown planner).
        ImportError: the engine's optional packages are missing.
    """
    from mppi_gym.agents.mppi import MPPIAgent
    from mppi_gym.engines import engine_class, resolve_engine
    from mppi_gym.planners import planner_class, planner_settings_from_strings
    from mppi_gym.settings import replace_from_strings

    overrides = {key: value for key, value in
                 (("num_samples", num_samples), ("horizon", horizon), ("seed", seed))
                 if value is not None}
    base_config = config if config is not None else task.mppi
    mppi = dataclasses.replace(base_config, **overrides) if overrides else base_config
    name = resolve_engine(engine)
    engine_class(name)  # ImportError where the engine's optional packages are missing
    settings = engine_settings
    if engine_options or tune_engine_settings is not None:
        if settings is None:
            settings = task.planner.engine(name)
        settings = replace_from_strings(settings, list(engine_options))
        if tune_engine_settings is not None:
            settings = tune_engine_settings(task, name, settings)
    rule = planner_settings_from_strings(planner, list(planner_settings))
    cls = MPPIAgent if planner == "mppi" else planner_class(planner)
    return cls(task, mppi, engine=name, settings=settings, planner_settings=rule,
               episodes=episodes)


def make_world(env_id: str, *, env_kwargs: Mapping[str, Any] | None = None,
               seed: int = 0) -> gym.Env:
    """``gym.make(env_id, **env_kwargs)``, reset once with ``seed`` (its first episode resets
    with the same seed again, so it is the same episode).

    Raises:
        BuildError: a bad ``env_kwargs`` (``"ID: why"``) or a first reset that fails with them
            (the world is closed).
    """
    import gymnasium as gym

    import mppi_gym  # noqa: F401 - registers the ids

    try:
        env = gym.make(env_id, **dict(env_kwargs or {}))
    except (TypeError, ValueError, FileNotFoundError) as err:
        raise BuildError(f"{env_id}: {err}") from None
    try:
        env.reset(seed=seed)
    except (TypeError, ValueError, RuntimeError) as err:
        env.close()
        raise BuildError(f"{env_id}: reset(seed={seed}) failed with these options: "
                         f"{err}") from None
    return env


def build_world_and_planner(env_id: str, *, env_kwargs: Mapping[str, Any] | None = None,
                            seed: int = 0, task_planner_options: Sequence[str] = (),
                            **planner_options: Any) -> tuple[gym.Env, SamplingPlanner]:
    """The world ``gym.make(env_id, **env_kwargs)`` and a planner over its task.

    The world is :func:`make_world`'s and the planner's noise is seeded with ``seed`` unless
    ``planner_options`` names another. ``task_planner_options`` are ``KEY=VALUE`` fields of the
    task's :class:`~mppi_gym.settings.PlannerSettings` (the planner's model copies only: the
    world keeps its own model); the other ``planner_options`` are :func:`build_planner`'s.

    Raises:
        BuildError: the message names what failed: the world (a bad ``env_kwargs``), its first
            reset, ``task_planner_options`` or the planner; the world is closed.
    """
    from mppi_gym.settings import replace_from_strings

    env = make_world(env_id, env_kwargs=env_kwargs, seed=seed)
    try:
        task = env.unwrapped.task  # type: ignore[attr-defined]
        try:
            task.planner = replace_from_strings(task.planner, list(task_planner_options))
        except ValueError as err:
            raise BuildError(f"--planner-option: {err}") from None
        planner_options.setdefault("seed", seed)
        try:
            agent = build_planner(task, **planner_options)
        except (TypeError, ValueError, ImportError) as err:
            raise BuildError(str(err)) from None
    except BaseException:
        env.close()
        raise
    return env, agent
