"""The loops that feed a viewer: :class:`ViewSession` (``mppi-gym view``) steps the world itself
and obeys pause and step; :class:`RealtimeViewer` rides on the real-time loop's hooks
(``mppi-gym run --realtime --viewer``).

In both, the page's requests are applied by the thread that owns what they change: a new goal
(:meth:`mppi_gym.envs.TaskEnv.set_goal`) by the world's, new cost weights
(:func:`~mppi_gym.viewer.controls.apply_weights`) between two plans.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from typing import Any

import numpy as np

from mppi_gym.viewer.controls import Controls, apply_weights

__all__ = ["PlanRecord", "RealtimeViewer", "ViewSession"]


@dataclasses.dataclass(frozen=True)
class PlanRecord:
    """One plan as the viewer saw it: ``seq`` counts the session's plans from 1; ``goal``
    (goal_dim,) is the goal part of the observation it was made from (what the planner
    planned for); ``episode`` and ``step`` say where in the run it came."""

    seq: int
    episode: int
    step: int
    goal: np.ndarray
    min_cost: float
    plan_time_s: float


class _Plans:
    """The newest :class:`PlanRecord`, and a wait for the next one (any thread)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.last: PlanRecord | None = None
        self.count = 0

    def add(self, episode: int, step: int, goal: np.ndarray, diagnostics: Any) -> None:
        with self._cond:
            self.count += 1
            self.last = PlanRecord(self.count, episode, step, np.array(goal, dtype=float),
                                   float(diagnostics.min_cost), float(diagnostics.plan_time_s))
            self._cond.notify_all()

    def wait_for(self, seq: int, timeout: float) -> PlanRecord | None:
        """The newest plan once there have been ``seq`` plans (None after ``timeout`` s)."""
        with self._cond:
            self._cond.wait_for(lambda: self.count >= seq, timeout)
            return self.last if self.count >= seq else None


class ViewSession:
    """MPPI driving a world step by step while a viewer shows both (``mppi-gym view``).

    Every step: the plan made from the current state is shown with the world, then (unless
    paused, or when Step is pressed) the world takes the plan's action. A goal, weights or a
    new episode asked for while paused is applied at once and planned for again, so the page
    shows the new plan without a step. Episodes follow one another from ``seed`` on; running,
    the world goes no faster than its control step in wall-clock time.

    Args:
        env: the world (``gym.make(ID)``); agent: an MPPI agent on its task; viewer: a
            :class:`~mppi_gym.viewer.web.WebViewer` (or anything with its ``show_*`` methods
            and a ``controls``).
        seed: the first episode's seed.
        paced: hold the world to wall-clock time (False: as fast as it plans).
    """

    def __init__(self, env: Any, agent: Any, viewer: Any, seed: int = 0,
                 paced: bool = True) -> None:
        self.env, self.agent, self.viewer = env, agent, viewer
        self.world = env.unwrapped
        self.task = self.world.task
        self.controls: Controls = viewer.controls
        self.seed = seed
        self.dt = float(self.task.control_dt)
        self.paced = paced
        self.plans = _Plans()
        self.episode = -1
        self.steps = 0  # world steps of the session
        self._obs: np.ndarray | None = None

    def run(self, max_steps: int | None = None) -> None:
        """Until :meth:`Controls.stop` (or ``max_steps`` world steps)."""
        self._new_episode()
        next_time = time.perf_counter()
        while not self.controls.stopped:
            if self._apply_requests():
                self._plan()
                continue
            if max_steps is not None and self.steps >= max_steps:
                break
            if not self.controls.may_step(timeout=0.1):
                next_time = time.perf_counter()
                continue
            if self.paced and not self.controls.paused:
                delay = next_time - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            next_time = time.perf_counter() + self.dt  # no catching up after a slow plan
            self._step()

    def _new_episode(self, plan: bool = True) -> None:
        self.episode += 1
        seed = self.seed + self.episode
        self._obs, _ = self.env.reset(seed=seed)
        self.agent.reset()
        self.viewer.show_episode(self.episode, seed, self.task.split_obs(self._obs).goal)
        if plan:
            self._plan()

    def _plan(self) -> None:
        assert self._obs is not None
        self._action = self.agent.act(self._obs)
        last = self.agent.last
        parts = self.task.split_obs(self._obs)
        self.viewer.show_world(self.world.model, self.world.data)
        self.viewer.show_plan(parts.qpos, last, force=self.controls.paused)
        self.plans.add(self.episode, self.steps, parts.goal, last)  # once it is drawn

    def _step(self) -> None:
        obs, _, terminated, truncated, info = self.env.step(self._action)
        self.steps += 1
        self._obs = obs
        self.viewer.show_status(step=f"{self.steps} (success {bool(info.get('is_success'))})")
        if terminated or truncated:
            self._new_episode()
        else:
            self._plan()

    def _apply_requests(self) -> bool:
        """Apply what the page asked for; True when anything changed."""
        changed = False
        if self.controls.take_reset():
            self._new_episode(plan=False)  # planned for below, with any other change
            changed = True
        goal = self.controls.take_goal()
        if goal is not None:
            try:
                self._obs = self.world.set_goal(goal)
                changed = True
                self.viewer.show_status(error="")
            except (TypeError, ValueError) as err:
                self.viewer.show_status(error=f"goal refused: {err}")
            self.viewer.show_goal(self.task.split_obs(self._obs).goal)
        weights = self.controls.take_weights()
        if weights is not None:
            try:
                new = apply_weights([self.task, self.agent.task], weights)
                changed = True
                self.viewer.show_status(error="", weights=str(new))
            except (TypeError, ValueError) as err:
                self.viewer.show_status(error=f"weights refused: {err}")
            self.viewer.show_weights(self.task.weights)
        return changed and not self.controls.stopped


class RealtimeViewer:
    """A viewer on the hooks of a :class:`~mppi_gym.realtime.RealtimeLoop`.

    ``on_step`` (the world's thread) draws the world and applies a new goal, which the
    planner sees from the next observation on; ``on_plan`` (the planner's thread) draws the
    plan and applies new weights before the next plan (that plan is late: the update is
    compiled again). Pause, step and new episode are not offered: the world's clock runs on.

    Args:
        env, agent: the loop's world and the agent behind its planner; viewer: a
            :class:`~mppi_gym.viewer.web.WebViewer` made with ``realtime=True``.
    """

    def __init__(self, env: Any, agent: Any, viewer: Any) -> None:
        self.env, self.agent, self.viewer = env, agent, viewer
        self.world = env.unwrapped
        self.task = self.world.task
        self.controls: Controls = viewer.controls
        self.plans = _Plans()
        self._episode = -1

    def attach(self, loop: Any) -> None:
        """Append this viewer's callbacks to ``loop.on_plan`` and ``loop.on_step``."""
        loop.on_plan.append(self.on_plan)
        loop.on_step.append(self.on_step)

    def on_step(self, event: Any) -> None:
        if event.episode != self._episode:
            self._episode = event.episode
            self.viewer.show_episode(event.episode, None, self.task.split_obs(event.obs).goal)
        goal = self.controls.take_goal()
        if goal is not None:
            try:
                self.world.set_goal(goal)
                self.viewer.show_status(error="")
            except (TypeError, ValueError) as err:
                self.viewer.show_status(error=f"goal refused: {err}")
        self.viewer.show_world(self.world.model, self.world.data)
        self.viewer.show_status(step=f"{event.step + 1} ({event.source})")

    def on_plan(self, event: Any) -> None:
        if event.plan.raw is not None:
            parts = self.task.split_obs(event.obs)
            self.viewer.show_plan(parts.qpos, event.plan.raw)
            self.plans.add(event.episode, event.step, parts.goal, event.plan.raw)
        weights = self.controls.take_weights()
        if weights is not None:
            try:
                new = apply_weights([self.task, self.agent.task], weights)
                self.viewer.show_status(error="", weights=str(new))
            except (TypeError, ValueError) as err:
                self.viewer.show_status(error=f"weights refused: {err}")
            self.viewer.show_weights(self.task.weights)
