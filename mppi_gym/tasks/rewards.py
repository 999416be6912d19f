"""Shaped rewards for reinforcement learning (``gym.make(id, reward="shaped")``).

The planner's cost (``reward="cost"``, the default: ``reward = -cost``) is what MPPI minimises,
but an RL agent learns little from it (benchmarks/NOTES.md, "RL baseline"). A task that offers
``reward="shaped"`` defines it here as a pure function of the world's metrics
(:class:`~mppi_gym.tasks.base.EpisodeMetrics` ``info``) and the action, in terms of:

    progress  w_progress (gamma phi(s') - phi(s)),  phi = -distance to the goal [m]
              (potential-based: it keeps the optimal policy of the discounted task, Ng et al.
              1999; phi of the terminal state is 0, and gamma must be the learner's discount)
    success   w_success once, on the step the task's own success is reached
    contact   -w_contact on every step with an obstacle contact
    clearance -w_clearance max(0, 1 - d / margin) on every step, d the robot's distance to the
              nearest obstacle [m] (negative inside it): a penalty for coming near, before any
              contact; off (w 0) by default, and only where the task gives a distance
    effort    -w_effort mean((a / a_max)^2) over the controls
    time      -w_time on every step: the episode ends at the goal, so lingering costs

Each task module says which distance and which weights it uses. A push (:class:`PushReward`)
has one potential per stage instead of one distance: the tool to the object, the tool behind the
object, the object to the goal, its yaw and the tool's height, each weighted. Success is always
the task's own metric (``info["is_success"]``), whatever the reward.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.tasks.features import in_float64

__all__ = ["GOAL_REWARD_TERMS", "EpisodeReward", "GoalReward", "GoalRewardWeights", "GoalTest",
           "PushReward", "PushRewardWeights", "contact_addresses", "control_effort",
           "goal_reward", "goal_reward_terms", "push_alignment"]


def _check_weights(weights: Any) -> None:
    """Every field of a weights dataclass a finite number >= 0, its ``gamma`` in (0, 1]."""
    name = type(weights).__name__
    for field in dataclasses.fields(weights):
        value = getattr(weights, field.name)
        if not isinstance(value, int | float) or isinstance(value, bool) \
                or not math.isfinite(value) or value < 0:
            raise ValueError(f"{name}.{field.name} must be a finite number >= 0, got {value!r}")
    if not 0.0 < weights.gamma <= 1.0:
        raise ValueError(f"{name}.gamma must be in (0, 1], got {weights.gamma!r}")


@dataclasses.dataclass(frozen=True)
class GoalRewardWeights:
    """Weights of the shaped goal-reaching reward (see the module docstring).

    Attributes:
        progress: per metre of potential-based progress toward the goal.
        success: once, on the step of success.
        contact: per control step with any obstacle contact.
        effort: per unit of mean((a / a_max)^2).
        time: per control step.
        clearance: per control step, times ``max(0, 1 - d / clearance_margin)`` (d: the robot's
            distance to the nearest obstacle [m]); 0: off.
        clearance_margin: the distance [m] from which the clearance term starts.
        gamma: the discount of the potential; set it to the RL algorithm's gamma.
    """

    progress: float = 10.0
    success: float = 10.0
    contact: float = 2.0
    effort: float = 0.01
    time: float = 0.0
    clearance: float = 0.0
    clearance_margin: float = 0.05
    gamma: float = 0.99

    def __post_init__(self) -> None:
        _check_weights(self)


# The shaped goal reward's terms (goal_reward_terms'), in order.
GOAL_REWARD_TERMS = ("progress", "success", "contact", "clearance", "effort", "time")


def control_effort(action: Any, ctrl_scale: Any) -> jax.Array:
    """() ``mean((a / a_max)^2)`` of ``action`` (nu,) relative to ``ctrl_scale`` (nu,); pure
    ``jax.numpy``."""
    return jnp.mean((jnp.asarray(action) / jnp.asarray(ctrl_scale)) ** 2)


def goal_reward_terms(distance_before: Any, distance_after: Any, *, terminated: Any,
                      success: Any, contact: Any, effort: Any,
                      weights: GoalRewardWeights, clearance: Any = math.inf
                      ) -> dict[str, jax.Array]:
    """The shaped reward's terms of one step (their sum is the reward), in ``jax.numpy``: the
    one definition that the Gymnasium world (:class:`GoalReward`, jitted, on floats) and the
    Brax environment (traced, on MJX data) both use.

    Args:
        distance_before, distance_after: () distance [m] of the tracked point to the goal
            before and after the step.
        terminated: () the step ends the episode (the goal reached): phi(s') = 0 then.
        success: () the task's success was reached on this step.
        contact: () an obstacle was touched during this step.
        effort: () mean((a / a_max)^2) of the step's action (:func:`control_effort`).
        weights: the terms' weights and the potential's discount (static under ``jit``).
        clearance: () the robot's distance [m] to the nearest obstacle after the step (inf:
            none known; the clearance term is then 0).

    Returns:
        name -> () array (the dtype of the distances: float32 on MJX, float64 from
        :class:`GoalReward`, which calls it under :func:`~mppi_gym.tasks.features.in_float64`),
        the names of :data:`GOAL_REWARD_TERMS`.
    """
    w = weights
    phi_before = -jnp.asarray(distance_before)
    phi_after = jnp.where(terminated, 0.0, -jnp.asarray(distance_after))
    if w.clearance and w.clearance_margin > 0:
        near = jnp.maximum(0.0, 1.0 - jnp.asarray(clearance) / w.clearance_margin)
    else:
        near = jnp.zeros_like(phi_before)
    one = jnp.ones_like(phi_before)
    return {
        "progress": w.progress * (w.gamma * phi_after - phi_before),
        "success": w.success * jnp.where(success, one, 0.0),
        "contact": -w.contact * jnp.where(contact, one, 0.0),
        "clearance": -w.clearance * near,
        "effort": -w.effort * jnp.asarray(effort, phi_before.dtype),
        "time": -w.time * one,
    }


_goal_reward_terms = jax.jit(goal_reward_terms, static_argnames="weights")
_control_effort = jax.jit(control_effort)


@dataclasses.dataclass(frozen=True)
class GoalTest:
    """What a goal-reaching task's metrics and shaped reward read, from data of either
    kind (``mujoco.MjData`` or MJX data: the same field names).

    Attributes:
        position: data -> the tracked point (the goal's dimensions), e.g. ``d.qpos[:2]``.
        radius: the success radius [m] around the goal.
        contact_sensors: ``sensordata`` addresses of the obstacles' ``contact`` sensors'
            first reading (found).
        clearance_geoms: the robot's collision geoms (capsules and boxes) whose gaps to the
            task's sphere obstacles (its scene: rows of x, y, z, radius) are the clearance
            term's distance in JAX (:class:`~mppi_gym.tasks.features.ArmGaps`); None where the
            task has no JAX clearance.
    """

    position: Callable[[Any], Any]
    radius: float
    contact_sensors: np.ndarray
    clearance_geoms: tuple[int, ...] | None = None


def contact_addresses(model: mujoco.MjModel, sensors: Sequence[str]) -> np.ndarray:
    """(n,) the ``sensordata`` address of each named ``contact`` sensor's first reading."""
    return np.array([int(model.sensor(name).adr[0]) for name in sensors])


class EpisodeReward(abc.ABC):
    """One episode's shaped reward: made at reset (:meth:`Task.shaped_reward`), then asked
    after every control step, once the metrics have reported it."""

    @abc.abstractmethod
    def step(self, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray,
             info: Mapping[str, Any]) -> dict[str, float]:
        """The reward's terms (name -> value; the reward is their sum) of the step just taken
        with ``action`` (nu,), from the step's metrics ``info``."""


class GoalReward(EpisodeReward):
    """:func:`goal_reward_terms` over an episode of a goal-reaching task.

    Reads the metrics' ``goal_distance`` [m], ``contact_count`` (steps with contact so far),
    ``is_success`` and ``goal_reached`` (:class:`~mppi_gym.tasks.ObstacleCourseMetrics`).

    Args:
        weights: the reward's weights.
        distance: the tracked point's distance [m] to the goal at the episode's start.
        ctrl_scale: (nu,) the largest magnitude of each control (effort is relative to it).
        clearance: the robot's distance [m] to the nearest obstacle in the world's data; None
            where the task has none (then a clearance weight is refused).
    """

    def __init__(self, weights: GoalRewardWeights, distance: float,
                 ctrl_scale: np.ndarray,
                 clearance: Callable[[mujoco.MjData], float] | None = None) -> None:
        if weights.clearance and clearance is None:
            raise ValueError(f"clearance weight {weights.clearance} given, but this task's "
                             "shaped reward has no obstacle distance; set clearance=0")
        self.clearance = clearance
        self.weights = weights
        self.distance = float(distance)
        scale = np.asarray(ctrl_scale, dtype=float)
        self.ctrl_scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
        self.contact_count = 0

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray,
             info: Mapping[str, Any]) -> dict[str, float]:
        distance = float(info["goal_distance"])
        count = int(info["contact_count"])
        effort = in_float64(_control_effort, np.asarray(action, dtype=float), self.ctrl_scale)
        terms = in_float64(_goal_reward_terms,
            self.distance, distance, terminated=bool(info.get("goal_reached",
                                                              info["is_success"])),
            success=bool(info["is_success"]), contact=count > self.contact_count,
            effort=effort, weights=self.weights,
            clearance=(self.clearance(data) if self.weights.clearance and self.clearance
                       else math.inf))
        self.distance, self.contact_count = distance, count
        return {name: float(value) for name, value in terms.items()}


def goal_reward(weights: GoalRewardWeights, data: mujoco.MjData,
                position: Callable[[mujoco.MjData], np.ndarray], goal: np.ndarray,
                ctrl_low: np.ndarray, ctrl_high: np.ndarray,
                clearance: Callable[[mujoco.MjData], float] | None = None) -> GoalReward:
    """A :class:`GoalReward` for an episode starting at ``data``, tracking ``position(data)``
    to ``goal``, with effort relative to the control range (and ``clearance``, the robot's
    distance to the nearest obstacle, for the clearance term)."""
    distance = float(np.linalg.norm(np.asarray(position(data), dtype=float) - goal))
    scale = np.maximum(np.abs(ctrl_low), np.abs(ctrl_high))
    return GoalReward(weights, distance, scale, clearance)


@dataclasses.dataclass(frozen=True)
class PushRewardWeights:
    """Weights of the shaped push reward (:class:`PushReward`): one potential per distance.

    Attributes:
        approach: per metre of progress of the tool tip toward the object's centre (3-D).
        align: per unit of progress of ``cos(alpha) + 1`` toward 0 (alpha: the angle between
            tool - object and goal - object, as in the planner's ``push_align``: 0 with the
            tool right behind the object, as seen from the goal).
        push: per metre of progress of the object toward the goal (xy; a pick's in 3-D).
        yaw: per radian of progress of the object's yaw toward the goal's.
        height: per metre of progress of the tip's height toward the object's mid-height.
        success: once, on the step of success.
        effort: per unit of mean((a / a_max)^2).
        time: per control step.
        contact: per control step with an obstacle contact (the metrics' ``contact_count``
            rose); 0: off, as for a push without obstacles.
        gamma: the potentials' discount; set it to the RL algorithm's gamma.
    """

    approach: float = 5.0
    align: float = 1.0
    push: float = 20.0
    yaw: float = 1.0
    height: float = 5.0
    success: float = 10.0
    effort: float = 0.01
    time: float = 0.0
    contact: float = 0.0
    gamma: float = 0.99

    def __post_init__(self) -> None:
        _check_weights(self)


# The distances of a push whose potentials PushReward weighs (PushRewardWeights fields).
PUSH_DISTANCES = ("approach", "align", "push", "yaw", "height")


def push_alignment(tool_rel: np.ndarray, goal_rel: np.ndarray) -> float:
    """The push reward's ``align`` distance, ``cos(alpha) + 1`` (0 with the tool right behind
    the object as seen from the goal, 2 in front), of the planner's ``push_align`` term.

    Args:
        tool_rel: (2,) tool - object in xy [m].
        goal_rel: (2,) goal - object in xy [m].
    """
    norms = float(np.linalg.norm(tool_rel) * np.linalg.norm(goal_rel))
    return float(tool_rel @ goal_rel) / (norms + 1e-6) + 1.0


class PushReward(EpisodeReward):
    """A push's shaped reward: per distance ``d`` of :data:`PUSH_DISTANCES`,
    ``w_d (gamma phi_d(s') - phi_d(s))`` with ``phi_d = -d`` (0 once the push succeeds, which
    ends the episode), plus ``w_success`` on success, ``-w_effort mean((a / a_max)^2)``,
    ``-w_time`` and, where ``w_contact`` is set, ``-w_contact`` on each step with an obstacle
    contact (read from the metrics' ``contact_count``); each term under its name in ``info``
    (``reward_push``, ...).

    Args:
        weights: the reward's weights.
        distances: ``data -> {name: distance}`` for every name of :data:`PUSH_DISTANCES`.
        data: the episode's start state.
        ctrl_scale: (nu,) the largest magnitude of each control (effort is relative to it).
    """

    def __init__(self, weights: PushRewardWeights,
                 distances: Callable[[mujoco.MjData], Mapping[str, float]],
                 data: mujoco.MjData, ctrl_scale: np.ndarray) -> None:
        self.weights = weights
        self.distances = distances
        self.before = self._checked(distances(data))
        scale = np.asarray(ctrl_scale, dtype=float)
        self.ctrl_scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
        self.contact_count = 0

    @staticmethod
    def _checked(d: Mapping[str, float]) -> dict[str, float]:
        if set(d) != set(PUSH_DISTANCES):
            raise ValueError(f"push distances must be {list(PUSH_DISTANCES)}, got {sorted(d)}")
        return {k: float(v) for k, v in d.items()}

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray,
             info: Mapping[str, Any]) -> dict[str, float]:
        w = self.weights
        success = bool(info["is_success"])
        after = self._checked(self.distances(data))
        terms = {name: getattr(w, name) * ((0.0 if success else -w.gamma * after[name])
                                           + self.before[name])
                 for name in PUSH_DISTANCES}
        effort = float(np.mean((np.asarray(action, dtype=float) / self.ctrl_scale) ** 2))
        terms.update(success=w.success * float(success), effort=-w.effort * effort,
                     time=-w.time)
        if w.contact:
            if "contact_count" not in info:
                raise ValueError(f"contact weight {w.contact} given, but this task's metrics "
                                 "count no obstacle contacts; set contact=0")
            count = int(info["contact_count"])
            terms["contact"] = -w.contact * float(count > self.contact_count)
            self.contact_count = count
        self.before = after
        return terms
