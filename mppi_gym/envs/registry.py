"""The registered ids: each one names a task class, its options and an episode length.

``import mppi_gym`` registers every id with Gymnasium (:func:`register_tasks`) and imports no
task: the task modules load when an id is made. :func:`make_task` builds an id's task without a
world, :func:`make_agent` an MPPI agent for an id or for a world's task.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import gymnasium as gym

    from mppi_gym.agents.mppi import MPPIAgent
    from mppi_gym.tasks.base import Task

__all__ = ["TASKS", "TaskSpec", "build_task", "env_id_argument", "make_agent", "make_task",
           "register_tasks", "resolve_task_class", "task_options", "task_spec"]

ENTRY_POINT = "mppi_gym.envs.task_env:TaskEnv"


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """One registered id: its task (``"module:ClassName"``), the task's options for this id,
    the episode length in control steps and a one-line summary."""

    id: str
    task: str
    max_episode_steps: int
    summary: str
    kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)


TASKS: tuple[TaskSpec, ...] = (
    TaskSpec("mppi_gym/PointNav-v0", "mppi_gym.tasks.point_nav:PointNavTask", 250,
             "3-DOF holonomic point robot to a goal 3.5 m away among 5 random obstacles"),
    TaskSpec("mppi_gym/PandaPush-v0", "mppi_gym.tasks.panda_push:PandaPushTask", 250,
             "Panda with a stick pushes a block to Pose 1 (0 deg) or Pose 2 (90 deg, goal_pose=2)"),
    TaskSpec("mppi_gym/PandaPushObjects-v0",
             "mppi_gym.tasks.panda_push_objects:PandaPushObjectsTask", 200,
             "Panda with a stick pushes object A-E (object=...) to one of three goal poses"),
    TaskSpec("mppi_gym/PandaReach-v0", "mppi_gym.tasks.panda_reach:PandaReachTask", 100,
             "7-DOF Panda reaches a random goal among 5 random sphere obstacles"),
    TaskSpec("mppi_gym/OmniPushBox-v0", "mppi_gym.tasks.omni_push_box:OmniPushBoxTask", 500,
             "omnidirectional base pushes a box to a goal pose between 2 obstacles (start=A|B)"),
    TaskSpec("mppi_gym/OmniPushSphere-v0",
             "mppi_gym.tasks.omni_push_sphere:OmniPushSphereTask", 400,
             "omnidirectional base rolls a ball to a goal between two walls (start=A|B)"),
    TaskSpec("mppi_gym/DiffDrivePushBox-v0",
             "mppi_gym.tasks.diff_drive_push_box:DiffDrivePushBoxTask", 750,
             "differential-drive robot (wheels on the floor) pushes OmniPushBox's box (start=A|B)"),
    TaskSpec("mppi_gym/MobilePickPlace-v0",
             "mppi_gym.tasks.mobile_pick_place:MobilePickPlaceTask", 750,
             "omni base + torque-controlled Panda (12 DOF) picks a cube, places it at [x, y, z]"),
)


def register_tasks() -> None:
    """Register every id of :data:`TASKS` with Gymnasium (ids already there are kept)."""
    from gymnasium.envs.registration import register, registry

    for spec in TASKS:
        if spec.id not in registry:
            register(id=spec.id, entry_point=ENTRY_POINT, max_episode_steps=spec.max_episode_steps,
                     kwargs={"task": spec.task, **spec.kwargs})


def task_spec(env_id: str) -> TaskSpec:
    """The :class:`TaskSpec` of a registered ``mppi_gym/...`` id."""
    for spec in TASKS:
        if spec.id == env_id:
            return spec
    raise ValueError(f"unknown task id {env_id!r}; registered ids: "
                     f"{', '.join(s.id for s in TASKS)} (see `mppi-gym list`)")


def env_id_argument(text: str) -> str:
    """An argparse type: a registered ``mppi_gym/...`` id, checked when the command line is read
    so that a typo does not wait for a world to be built."""
    import argparse

    try:
        task_spec(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def resolve_task_class(task: type[Task] | str) -> type[Task]:
    """A task class, or one named ``"package.module:ClassName"`` (imported on demand)."""
    if isinstance(task, str):
        module_name, sep, class_name = task.partition(":")
        if not sep:
            raise ValueError(f"task {task!r} must be a Task class or 'module:ClassName'")
        try:
            task = getattr(importlib.import_module(module_name), class_name)
        except (ImportError, AttributeError) as err:
            raise ValueError(f"cannot import task {task!r}: {err}") from err
    from mppi_gym.tasks.base import Task

    if not (isinstance(task, type) and issubclass(task, Task)):
        raise TypeError(f"task must be a mppi_gym.tasks.Task subclass, got {task!r}")
    return task


def task_options(cls: type) -> list[str]:
    """The keyword arguments a task class accepts, over its whole class hierarchy."""
    names: list[str] = []
    for klass in cls.__mro__:
        if "__init__" not in vars(klass) or klass is object:
            continue
        for p in inspect.signature(klass.__init__).parameters.values():  # type: ignore[misc]
            if p.name != "self" and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
                names.append(p.name)
    return list(dict.fromkeys(names))


def build_task(task: type[Task] | str, kwargs: Mapping[str, Any], context: str = "") -> Task:
    """``task`` (a class or ``"module:ClassName"``) built with ``kwargs``; an option the class
    does not take raises a TypeError listing the ones it does (``context`` ends the message)."""
    cls = resolve_task_class(task)
    unknown = sorted(set(kwargs) - set(task_options(cls)))
    if unknown:
        raise TypeError(f"{cls.__name__} has no option {', '.join(map(repr, unknown))}; its "
                        f"options: {', '.join(task_options(cls))}{context}")
    return cls(**kwargs)


def make_task(env_id: str, **kwargs: Any) -> Task:
    """The task of a registered id, built with the id's options and ``kwargs`` over them (as
    ``gym.make(env_id, **kwargs)`` would build it), without building a world."""
    spec = task_spec(env_id)
    return build_task(spec.task, {**spec.kwargs, **kwargs}, context=f" ({env_id})")


def make_agent(env: gym.Env | str, *, engine: str = "auto", settings: Any = None,
               episodes: int = 1, **config: Any) -> MPPIAgent:
    """An MPPI agent for a world or a registered id, the task's defaults with overrides.

    Args:
        env: a world (``gym.make(...)``; its task is shared, no second world is built) or a
            registered id (its task is built without a world, see :func:`make_task`).
        engine: ``auto`` (warp on a CUDA GPU, else mujoco), ``mujoco``, ``mjx`` or ``warp``.
        settings: that engine's settings (e.g. ``WarpSettings(iterations=4)``); None: the
            task's own for that engine.
        episodes: E episodes (worlds) planned together in one engine call: ``act_batch`` or
            ``predict`` with E observations (engine ``mujoco``); 1: ``act`` on one.
        **config: :class:`~mppi_gym.settings.MPPIConfig` fields over the task's, e.g.
            ``num_samples=1024``.
    """
    from mppi_gym.agents.mppi import MPPIAgent
    from mppi_gym.envs.builder import build_planner

    task: Task | None
    if isinstance(env, str):
        task = make_task(env)
    else:
        task = getattr(env.unwrapped, "task", None)
        if task is None:
            raise TypeError(f"{env!r} is not an mppi_gym world (it has no task); pass a "
                            "registered id or an env made with gym.make('mppi_gym/...')")
    mppi = dataclasses.replace(task.mppi, **config) if config else task.mppi
    agent = build_planner(task, engine=engine, engine_settings=settings, config=mppi,
                          episodes=episodes)
    assert isinstance(agent, MPPIAgent)
    return agent
