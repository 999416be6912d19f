"""Worlds: one generic Gymnasium env over any task (:class:`TaskEnv`), and the registry of ids.

``TaskEnv`` loads on first use, so that ``import mppi_gym`` (which registers the ids) stays
light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mppi_gym.envs.registry import TASKS, TaskSpec, make_agent, make_task, register_tasks, task_spec

if TYPE_CHECKING:
    from mppi_gym.envs.task_env import TaskEnv

__all__ = ["TASKS", "TaskEnv", "TaskSpec", "make_agent", "make_task", "register_tasks",
           "task_spec"]


def __getattr__(name: str) -> Any:
    if name == "TaskEnv":
        from mppi_gym.envs.task_env import TaskEnv

        return TaskEnv
    raise AttributeError(f"module 'mppi_gym.envs' has no attribute {name!r}")
