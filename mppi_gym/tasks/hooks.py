"""The optional hooks of a :class:`~mppi_gym.tasks.Task` for the RL baselines and fabrics:
the rewards a world offers, the shaped reward, the RL feature maps, the goal test in JAX and
the fabrics problem. Each default refuses by name and says what to implement (or gives None
where the hook is a question), so the baselines never need to know a task's class.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import mujoco

if TYPE_CHECKING:
    from mppi_gym.tasks.episode import Episode
    from mppi_gym.tasks.fabrics import FabricsProblem
    from mppi_gym.tasks.features import RLFeatures
    from mppi_gym.tasks.rewards import EpisodeReward, GoalTest

__all__ = ["BaselineHooks"]


class BaselineHooks:
    """The hooks :class:`~mppi_gym.tasks.Task` inherits (see its attributes
    ``default_reward_weights`` and ``feature_maps``)."""

    default_reward_weights: ClassVar[Any] = None
    feature_maps: ClassVar[tuple[str, ...]] = ()

    # ------------------------------------------------------------------ rewards for RL

    @property
    def rewards(self) -> tuple[str, ...]:
        """The rewards a world of this task offers: ``"cost"`` (``-cost``) always, and
        ``"shaped"`` where the task defines :meth:`shaped_reward`."""
        return ("cost",) if self.default_reward_weights is None else ("cost", "shaped")

    def reward_weights(self, reward: str, weights: Any = None) -> Any:
        """The weights of the world's reward option ``reward`` (None for ``"cost"``):
        ``weights`` or the task's :attr:`default_reward_weights`; a one-line error for a
        reward the task does not offer or weights of another type."""
        name = type(self).__name__
        if reward not in self.rewards:
            raise ValueError(f"{name} has no reward {reward!r}; its rewards: "
                             f"{', '.join(map(repr, self.rewards))}")
        if reward == "cost":
            if weights is not None:
                raise ValueError(f"reward_weights apply to reward='shaped', not to "
                                 f"reward='cost' ({name})")
            return None
        default = self.default_reward_weights
        if weights is None:
            return default
        if not isinstance(weights, type(default)):
            raise TypeError(f"{name}: reward_weights must be {type(default).__qualname__}, "
                            f"got {type(weights).__name__}")
        return weights

    def shaped_reward(self, model: mujoco.MjModel, data: mujoco.MjData, episode: Episode,
                      weights: Any) -> EpisodeReward:
        """A fresh shaped reward of one episode (made when the world has reset to
        ``episode``, with :meth:`reward_weights`); see :mod:`mppi_gym.tasks.rewards`."""
        raise NotImplementedError(
            f"{type(self).__name__} defines no shaped reward; use reward='cost'")

    # ------------------------------------------------------------------ hooks of the baselines

    def rl_features(self, name: str) -> RLFeatures:
        """The RL feature map ``name`` (one of :attr:`feature_maps`): the observation
        re-expressed for a policy, written once in ``jax.numpy``
        (:class:`~mppi_gym.tasks.features.RLFeatures`). Default: none."""
        raise NotImplementedError(
            f"{type(self).__name__} defines no RL feature map {name!r}: implement "
            f"{type(self).__name__}.rl_features(name) returning a "
            "mppi_gym.tasks.features.RLFeatures, and list the name in feature_maps")

    def goal_test(self, model: mujoco.MjModel) -> GoalTest | None:
        """The goal test of a goal-reaching task (tracked point, radius, contact sensors),
        readable from MJX data as from ``mujoco.MjData``
        (:class:`~mppi_gym.tasks.rewards.GoalTest`): what the Brax environment ends episodes
        and pays the shaped reward by. Default None: no goal in JAX (Brax runs such a task
        to the time limit, with ``reward="cost"`` only)."""
        return None

    def fabrics_problem(self, planner: Mapping[str, str]) -> FabricsProblem:
        """The task as the fabrics baseline sees it (robot kinematics, collision bodies,
        goal; :class:`~mppi_gym.tasks.fabrics.FabricsProblem`), with ``planner`` expressions
        over the task's own settings (``ParameterizedFabricPlanner`` keyword arguments,
        already checked by name). Default: none."""
        raise NotImplementedError(
            f"no fabrics problem for task {type(self).__name__}: implement "
            f"{type(self).__name__}.fabrics_problem(planner) returning a "
            "mppi_gym.tasks.fabrics.FabricsProblem (as PointNavTask and PandaReachTask do)")
