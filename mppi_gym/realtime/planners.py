"""What the real-time loop plans with: a :class:`Planner` gives a :class:`Plan` for an observation.

:class:`AgentPlanner` is an MPPI agent in this process; the bridge's
:class:`~mppi_gym.realtime.client.RemotePlanner` is one in another process (or on another
machine), behind the same protocol, so the same loop drives a world with either.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from mppi_gym.settings import settings

__all__ = ["REALTIME_BUDGET_FRACTION", "AgentPlanner", "Command", "Plan", "PlanFollower",
           "Planner", "RealtimeSettings", "plan_diagnostics", "realtime_rollout_budget"]

# The share of the planner's period a real-time rollout may take by default: the rest is for
# the update, the host copy and the thread hand-offs, which also slow down under load.
REALTIME_BUDGET_FRACTION = 0.5


@dataclasses.dataclass(frozen=True)
class Plan:
    """One plan, for the control steps that start at the observation it was made from.

    Attributes:
        actions: (T, nu) ``actions[i]`` is for control step i after the observation (the
            agent's U*; ``actions[0]`` is what ``act`` returned).
        diagnostics: scalars of the plan (``plan_time_s``, ``min_cost``, ``ess``, ``beta``,
            ``eta``, ``num_finite``, ``num_diverged``, ``num_rolled`` of ``num_samples``;
            over the bridge also the server's times).
        raw: the agent's :class:`~mppi_gym.agents.PlanDiagnostics` for a planner in this
            process (costs, weights, sampled controls, rollouts; valid until the next plan),
            None over the bridge.
    """

    actions: np.ndarray
    diagnostics: Mapping[str, float]
    raw: Any = None

    def __post_init__(self) -> None:
        actions = np.asarray(self.actions, dtype=np.float64)
        if actions.ndim != 2 or actions.shape[0] < 1:
            raise ValueError(f"a plan's actions must be (T, nu) with T >= 1, got shape "
                             f"{actions.shape}")
        if not np.all(np.isfinite(actions)):
            raise ValueError("a plan's actions hold NaN or inf")
        object.__setattr__(self, "actions", actions)


class Planner(Protocol):
    """Anything the loop can plan with.

    ``brake`` (nu,) is what the world applies when no plan comes in time; ``dt`` the control
    step (seconds) a plan's rows are spaced by. ``plan`` blocks while it plans and returns
    None when it has no plan this time (a remote planner that timed out); ``reset`` starts a
    new episode (forgets the warm start).
    """

    brake: np.ndarray
    dt: float

    def plan(self, obs: np.ndarray) -> Plan | None: ...

    def reset(self) -> None: ...


def plan_diagnostics(last: Any) -> dict[str, float]:
    """The scalars of an agent's :class:`~mppi_gym.agents.PlanDiagnostics`, JSON-ready
    (an infinite or NaN ``min_cost``, when no rollout had a finite cost, stays a float)."""
    return {"plan_time_s": float(last.plan_time_s), "min_cost": float(last.min_cost),
            "ess": float(last.ess), "beta": float(last.beta), "eta": float(last.eta),
            "num_finite": int(last.num_finite), "num_diverged": int(last.num_diverged),
            "num_rolled": int(last.num_rolled), "num_samples": int(np.size(last.costs))}


class AgentPlanner:
    """An MPPI agent (``act(obs)``, ``reset()``, ``last.plan``) in this process as a Planner.

    Args:
        agent: e.g. ``mppi_gym.make_agent(env)``.
        brake: (nu,) the stop; default: the agent's task's :meth:`~mppi_gym.tasks.Task.
            brake_action` (zero velocity for a velocity-controlled robot).
    """

    def __init__(self, agent: Any, brake: np.ndarray | None = None) -> None:
        task = getattr(agent, "task", None)
        if brake is None:
            if task is None:
                raise TypeError(f"{type(agent).__name__} has no task to take a brake action "
                                "from; pass brake=(nu,) array")
            brake = task.brake_action()
        self.agent = agent
        self.brake = np.asarray(brake, dtype=np.float64)
        self.dt = float(task.control_dt) if task is not None else math.nan

    def plan(self, obs: np.ndarray) -> Plan:
        self.agent.act(obs)
        last = self.agent.last
        return Plan(np.array(last.plan, dtype=np.float64), plan_diagnostics(last), raw=last)

    def reset(self) -> None:
        self.agent.reset()


@settings
class RealtimeSettings:
    """How the real-time loop runs (``mppi-gym run --realtime``).

    Attributes:
        rate_hz: how often the planner plans (a tick every 1 / rate s); None: once per
            control step of the task (1 / control dt).
        timeout_s: the world brakes when no plan has arrived for this long; None: five
            planner periods (0.2 s at 25 Hz).
        first_plan_timeout_s: how long an episode waits for its first plan (the world starts
            when it comes; the first plan of a run includes JIT compilation).
    """

    rate_hz: float | None = None
    timeout_s: float | None = None
    first_plan_timeout_s: float = 120.0

    def __post_init__(self) -> None:
        for name in ("rate_hz", "timeout_s", "first_plan_timeout_s"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"RealtimeSettings.{name} must be a positive number of "
                                 f"{'Hz' if name == 'rate_hz' else 'seconds'}, got {value!r}")

    def rate(self, control_dt: float) -> float:
        """The planner rate [Hz] for a task whose control step is ``control_dt`` s."""
        return self.rate_hz if self.rate_hz is not None else 1.0 / control_dt

    def timeout(self, control_dt: float) -> float:
        """The brake timeout [s] (see :attr:`timeout_s`)."""
        return self.timeout_s if self.timeout_s is not None else 5.0 / self.rate(control_dt)


@dataclasses.dataclass(frozen=True)
class Command:
    """What to apply now: ``action`` (nu,); ``source`` ``"plan"`` (row ``index`` of plan
    ``seq``) or ``"brake"``, with ``why`` ``"no plan"``, ``"timeout"`` or ``"exhausted"``."""

    action: np.ndarray
    source: str
    why: str = ""
    seq: int = -1
    index: int = -1


class PlanFollower:
    """The robot side of real time: plays the newest plan by time and brakes without one.

    A plan made from the observation taken at ``obs_time`` says ``actions[i]`` for the control
    step that starts at ``obs_time + i dt``; :meth:`command` at time ``t`` gives row
    ``round((t - obs_time) / dt)``, or the brake when no plan has been received for
    ``timeout_s`` (``now - received > timeout_s``) or the plan has run out. The real-time loop
    uses one; a robot process behind the bridge does the same (see the README, "Real time and
    the bridge"). :meth:`update` and :meth:`command` may be called from different threads.

    Args:
        brake: (nu,) the stop; dt: the control step [s]; timeout_s: see above.
    """

    def __init__(self, brake: np.ndarray, dt: float, timeout_s: float) -> None:
        if not (math.isfinite(dt) and dt > 0 and math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"dt and timeout_s must be positive seconds, got {dt!r}, "
                             f"{timeout_s!r}")
        self.brake = np.asarray(brake, dtype=np.float64)
        self.dt = float(dt)
        self.timeout_s = float(timeout_s)
        # (seq, actions (T, nu), obs_time, received), replaced whole: one atomic reference
        self._newest: tuple[int, np.ndarray, float, float] | None = None

    def update(self, actions: np.ndarray, obs_time: float, received: float, seq: int) -> None:
        """A new plan: ``actions`` (T, nu) from the observation taken at ``obs_time``,
        received at ``received`` (both on the clock :meth:`command` is given)."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.ndim != 2 or actions.shape[1:] != self.brake.shape:
            raise ValueError(f"plan actions must be (T, {self.brake.size}), got "
                             f"{actions.shape}")
        self._newest = (seq, actions, float(obs_time), float(received))

    def command(self, t: float, now: float | None = None) -> Command:
        """The command for the control step starting at ``t``; ``now`` (default ``t``) is
        the clock the timeout is measured on."""
        newest = self._newest
        now = t if now is None else now
        if newest is None:
            return Command(self.brake, "brake", "no plan")
        seq, actions, obs_time, received = newest
        if now - received > self.timeout_s:
            return Command(self.brake, "brake", "timeout", seq)
        index = max(0, math.floor((t - obs_time) / self.dt + 0.5))
        if index >= len(actions):
            return Command(self.brake, "brake", "exhausted", seq)
        return Command(actions[index], "plan", "", seq, index)


def realtime_rollout_budget(engine: str, settings: Any, rate_hz: float,
                            fraction: float = REALTIME_BUDGET_FRACTION) -> tuple[Any, str]:
    """An engine's settings for real time at ``rate_hz``, and a line saying what was chosen.

    A real-time planner should meet its rate by planning less, not by missing it: where the
    engine can bound a rollout's time (``mujoco``: ``MujocoSettings.budget_ms``) and no budget
    is set, the rollout gets ``fraction`` of the period, with fewer samples where the machine
    is slow. Settings that already hold a budget are kept. Engines that cannot bound their
    time (``mjx``, ``warp``) keep their settings and the line says so.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
    if not hasattr(settings, "budget_ms"):
        return settings, (f"the {engine!r} engine cannot bound a rollout's time: a slow step "
                          "misses its deadline rather than planning fewer samples")
    if settings.budget_ms is not None:
        return settings, f"rollout budget {settings.budget_ms:g} ms (as given)"
    budget = round(fraction * 1e3 / rate_hz, 3)
    return (dataclasses.replace(settings, budget_ms=budget),
            f"rollout budget {budget:g} ms ({fraction:.0%} of the {rate_hz:g} Hz period; "
            "--engine-option budget_ms=None rolls out all K every time)")
