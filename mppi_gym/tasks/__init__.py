"""Tasks: each module is one problem (model, cost, randomization, planner defaults, episodes,
success metrics); the base classes and shared helpers are public here.

Nothing in this layer imports Gymnasium: :class:`mppi_gym.envs.TaskEnv` makes any task a world.
"""

from mppi_gym.engines.base import FieldEdits, Trajectory
from mppi_gym.engines.model_edits import apply_edits, primitive_geom_edits
from mppi_gym.tasks.base import Episode, EpisodeMetrics, ObsParts, Task, asset_path
from mppi_gym.tasks.costs import contact_normal_force, wrap_angle
from mppi_gym.tasks.metrics import ObstacleCourseMetrics
from mppi_gym.tasks.mobile_push import (
    MobilePushMetrics,
    MobilePushTask,
    MobilePushWeights,
    Obstacle,
)

__all__ = [
    "Episode",
    "EpisodeMetrics",
    "FieldEdits",
    "MobilePushMetrics",
    "MobilePushTask",
    "MobilePushWeights",
    "ObsParts",
    "Obstacle",
    "ObstacleCourseMetrics",
    "Task",
    "Trajectory",
    "apply_edits",
    "asset_path",
    "contact_normal_force",
    "primitive_geom_edits",
    "wrap_angle",
]
