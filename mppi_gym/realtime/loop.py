"""The real-time loop: the world steps in wall-clock time while the planner plans in its own thread.

::

    world (the calling thread), a step every control dt     planner thread, a tick every 1/rate s
      plan = the newest plan (a PlanFollower)                  obs = the newest observation
      action = plan.actions[k - j]                             (waits for one newer than the last
        (k: this step; j: the step of the plan's                it planned on, until the tick's
        observation: the plan is played by time), or the        deadline, the next tick)
        brake when no plan came for timeout_s or the plan      plan = planner.plan(obs)
        ran out                                                 the newest plan wins; on_plan(...)
      obs = env.step(action); it replaces the last one

Each episode waits for its first plan (made from the reset observation, so the first plan of a
run includes JIT compilation) and then starts the world's clock; world step k runs at
``t0 + k dt``. A plan is late when it is done after its tick's deadline (the next tick); ticks
that pass while the planner is still busy are skipped; both count as deadline misses. Ticks
with no new observation (a planner faster than the world) are idle, not missed.

Hooks (for a viewer): ``on_plan`` callbacks get a :class:`PlanEvent` in the planner thread,
right after each plan (keep them short: they delay the next plan; ``event.plan.raw`` is valid
only until then); ``on_step`` callbacks get a :class:`StepEvent` in the world thread after each
step. :meth:`RealtimeLoop.stop` ends the run from any thread.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mppi_gym.realtime.planners import Plan, PlanFollower, Planner, RealtimeSettings
from mppi_gym.realtime.stats import EpisodeRecord

__all__ = ["PlanEvent", "RealtimeLoop", "StepEvent"]


@dataclasses.dataclass(frozen=True)
class PlanEvent:
    """A new plan. ``obs`` (obs_dim,) is the observation of world step ``step`` that ``plan``
    was made from; ``seq`` counts the episode's plans from 0 (the first, before the world
    starts); times are ``time.perf_counter`` seconds: the observation taken, planning started
    and done; ``late``: done after its tick's deadline."""

    episode: int
    seq: int
    step: int
    obs: np.ndarray
    plan: Plan
    obs_time: float
    start_time: float
    done_time: float
    late: bool


@dataclasses.dataclass(frozen=True)
class StepEvent:
    """A world step: ``action`` (nu,) applied at step ``step`` (0-based), ``source`` ``"plan"``
    (row ``index`` of plan ``plan_seq``) or ``"brake"`` (``why``: ``"timeout"`` or
    ``"exhausted"``, with ``plan_seq`` the plan that timed out or ran out), then the step's
    ``obs``, ``reward``, ``info`` and ``time`` (perf_counter s)."""

    episode: int
    step: int
    action: np.ndarray
    source: str
    why: str
    plan_seq: int
    index: int
    obs: np.ndarray
    reward: float
    info: dict[str, Any]
    time: float


@dataclasses.dataclass(frozen=True)
class _Observation:
    step: int
    obs: np.ndarray
    time: float


class _Episode:
    """What the world and the planner thread share during one episode."""

    def __init__(self, index: int, follower: PlanFollower) -> None:
        self.index = index
        self.cond = threading.Condition()
        self.obs: _Observation | None = None  # the newest observation (newest wins)
        self.follower = follower  # the newest plan, played by time
        self.obs_times: dict[int, float] = {}  # plan seq -> when its observation was taken
        self.first: Plan | None = None  # the plan of the reset observation
        self.first_plan = threading.Event()
        self.started = threading.Event()
        self.done = threading.Event()
        self.t0 = math.nan  # the world's clock origin, set before `started`
        self.error: BaseException | None = None

    def publish(self, item: _Observation) -> None:
        with self.cond:
            self.obs = item
            self.cond.notify_all()

    def newer_than(self, step: int, until: float, clock: Callable[[], float]
                   ) -> _Observation | None:
        """The newest observation after ``step``, waiting for one until ``until``."""
        with self.cond:
            while not self.done.is_set():
                if self.obs is not None and self.obs.step > step:
                    return self.obs
                left = until - clock()
                if left <= 0:
                    return None
                self.cond.wait(left)
        return None

    def finish(self) -> None:
        self.done.set()
        with self.cond:
            self.cond.notify_all()


class RealtimeLoop:
    """A world stepped in wall-clock time by the plans of a planner in its own thread.

    Args:
        env: a Gymnasium world; its control step is ``env.unwrapped.task.control_dt`` (or
            ``env.unwrapped.dt``).
        planner: an :class:`~mppi_gym.realtime.planners.AgentPlanner` (MPPI here) or a
            :class:`~mppi_gym.realtime.client.RemotePlanner` (MPPI behind the bridge).
        settings: rate, brake timeout (:class:`RealtimeSettings`).
        on_plan, on_step: callbacks (see the module docstring); more can be appended to
            ``loop.on_plan`` / ``loop.on_step``.
    """

    def __init__(self, env: Any, planner: Planner, settings: RealtimeSettings | None = None,
                 *, on_plan: Callable[[PlanEvent], None] | None = None,
                 on_step: Callable[[StepEvent], None] | None = None) -> None:
        self.settings = settings if settings is not None else RealtimeSettings()
        if not isinstance(self.settings, RealtimeSettings):
            raise TypeError(f"settings must be RealtimeSettings, got {self.settings!r}")
        world = env.unwrapped
        task = getattr(world, "task", None)
        self.dt = float(task.control_dt if task is not None else world.dt)
        self.env = env
        self.planner = planner
        self.brake = np.asarray(planner.brake, dtype=np.float64)
        if self.brake.shape != env.action_space.shape:
            raise ValueError(f"the planner's brake action has shape {self.brake.shape}, the "
                             f"world's actions {env.action_space.shape}")
        self.rate_hz = self.settings.rate(self.dt)
        self.timeout_s = self.settings.timeout(self.dt)
        self.on_plan: list[Callable[[PlanEvent], None]] = [on_plan] if on_plan else []
        self.on_step: list[Callable[[StepEvent], None]] = [on_step] if on_step else []
        self.clock = time.perf_counter
        self._stop = threading.Event()
        self._episodes = 0

    def stop(self) -> None:
        """End the run: the current episode stops after its next step (thread-safe)."""
        self._stop.set()

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    # ------------------------------------------------------------------ the run

    def run(self, episodes: int | None = None, seed: int = 0, duration_s: float | None = None,
            progress: Callable[[int, EpisodeRecord], None] | None = None
            ) -> list[EpisodeRecord]:
        """Episodes ``seed, seed + 1, ...``: ``episodes`` of them, or (``duration_s``) as many as
        start within that many seconds (the last one runs to its end); ``progress(i, record)``
        after each. Ends early on :meth:`stop`."""
        if (episodes is None) == (duration_s is None):
            raise ValueError("give episodes or duration_s, one of them")
        if episodes is not None and episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s must be a positive number of seconds, got "
                             f"{duration_s!r}")
        records: list[EpisodeRecord] = []
        self.warm_up(seed)
        start = self.clock()
        while not self.stopped:
            if episodes is not None and len(records) >= episodes:
                break
            if duration_s is not None and self.clock() - start >= duration_s:
                break
            record = self.run_episode(seed + len(records))
            if record.steps == 0:  # stopped before its first plan came
                break
            records.append(record)
            if progress is not None:
                progress(len(records) - 1, record)
        return records

    def warm_up(self, seed: int = 0) -> None:
        """One step of the world from ``reset(seed=seed)``, before the clock runs: a world's
        first step can compile (a jitted cost), which would make the first episode late.
        :meth:`run` does it; the episodes reset the world again."""
        self.env.reset(seed=seed)
        self.env.step(self.brake)

    def run_episode(self, seed: int) -> EpisodeRecord:
        """One episode from ``env.reset(seed=seed)`` until it terminates, is truncated or the
        loop is stopped; raises what the planner raised."""
        ep = _Episode(self._episodes, PlanFollower(self.brake, self.dt, self.timeout_s))
        self._episodes += 1
        record = EpisodeRecord(seed=seed, rate_hz=self.rate_hz, dt=self.dt)
        obs, _ = self.env.reset(seed=seed)
        self.planner.reset()
        ep.publish(_Observation(0, np.asarray(obs), self.clock()))
        thread = threading.Thread(target=self._plan_thread, args=(ep, record),
                                  name=f"mppi-planner-{ep.index}", daemon=True)
        thread.start()
        try:
            self._world(ep, record)
        finally:
            ep.finish()
            thread.join()
        if ep.error is not None:
            raise ep.error
        return record

    # ------------------------------------------------------------------ the world

    def _world(self, ep: _Episode, record: EpisodeRecord) -> None:
        wait = self.settings.first_plan_timeout_s
        while not ep.first_plan.wait(min(wait, 0.1)):
            wait -= 0.1
            if ep.error is not None or self.stopped:
                return
            if wait <= 0:
                raise TimeoutError(f"no first plan within {self.settings.first_plan_timeout_s} s"
                                   " (RealtimeSettings.first_plan_timeout_s)")
        ep.t0 = self.clock()
        assert ep.first is not None
        ep.follower.update(ep.first.actions, ep.t0, ep.t0, 0)
        ep.started.set()
        record.start_time = ep.t0
        used: set[int] = set()
        k = 0
        while True:
            target = ep.t0 + k * self.dt
            now = self.clock()
            if now < target:
                time.sleep(target - now)
            elif now > target + self.dt:
                record.world_late_steps += 1  # started more than a control step late
            now = self.clock()
            # Played by the world's clock: step k starts at t0 + k dt, the plan of step j's
            # observation at t0 + j dt; the timeout runs on the wall clock.
            cmd = ep.follower.command(target, now)
            action = cmd.action
            if cmd.source == "plan":
                if cmd.seq not in used:
                    used.add(cmd.seq)
                    if cmd.seq > 0:  # the first plan came before the world's clock started
                        record.latency_s.append(now - ep.obs_times[cmd.seq])
            else:
                record.brakes[cmd.why] += 1
            obs, reward, terminated, truncated, info = self.env.step(action)
            k += 1
            t = self.clock()
            ep.publish(_Observation(k, np.asarray(obs), t))
            record.step(info, float(reward))
            for callback in self.on_step:
                callback(StepEvent(ep.index, k - 1, np.array(action), cmd.source, cmd.why,
                                   cmd.seq, cmd.index, np.asarray(obs), float(reward), info, t))
            if terminated or truncated or self.stopped or ep.error is not None:
                break
        record.end_time = max(self.clock(), ep.t0 + k * self.dt)  # the last step's end

    # ------------------------------------------------------------------ the planner

    def _plan_thread(self, ep: _Episode, record: EpisodeRecord) -> None:
        try:
            self._plan_loop(ep, record)
        except BaseException as err:  # handed to the world thread, raised there
            ep.error = err
            ep.finish()

    def _plan_loop(self, ep: _Episode, record: EpisodeRecord) -> None:
        first = ep.obs
        assert first is not None
        self._plan_once(ep, record, first, seq=0, late=False)
        ep.first_plan.set()
        while not ep.started.wait(0.1):
            if ep.done.is_set():
                return
        period = 1.0 / self.rate_hz
        n, seq, last_step = 0, 1, first.step
        while not ep.done.is_set():
            tick = ep.t0 + n * period
            left = tick - self.clock()
            if left > 0 and ep.done.wait(left):
                return
            deadline = tick + period
            item = ep.newer_than(last_step, deadline, self.clock)
            if item is None:
                if not ep.done.is_set():
                    record.idle_ticks += 1
                    record.ticks += 1
                n += 1
                continue
            done = self._plan_once(ep, record, item, seq, late=None, deadline=deadline)
            last_step = item.step
            seq += 1
            record.ticks += 1
            if done > deadline:
                record.late_plans += 1
                # ticks that began while this plan was still running: skipped
                resume = math.ceil((done - ep.t0) / period)
                skipped = max(0, resume - (n + 1))
                record.skipped_ticks += skipped
                record.ticks += skipped
                n = max(n + 1, resume)
            else:
                n += 1

    def _plan_once(self, ep: _Episode, record: EpisodeRecord, item: _Observation, seq: int,
                   late: bool | None, deadline: float = math.inf) -> float:
        start = self.clock()
        plan = self.planner.plan(item.obs)
        done = self.clock()
        if ep.done.is_set():  # the episode ended while it was planning
            return done
        if plan is None:  # e.g. the bridge timed out: no new plan, the world's timeout runs on
            record.no_plan += 1
            return done
        if plan.actions.shape[1:] != self.brake.shape:
            raise ValueError(f"the planner returned actions of shape {plan.actions.shape}, "
                             f"expected (T, {self.brake.shape[0]})")
        ep.obs_times[seq] = item.time
        if seq == 0:  # the world hands it to the follower when its clock starts
            ep.first = plan
        else:  # played by the world's clock: step j's observation is at t0 + j dt
            ep.follower.update(plan.actions, ep.t0 + item.step * self.dt, done, seq)
        if seq > 0:
            record.plan(done - start, done - item.time, plan.diagnostics)
        event = PlanEvent(ep.index, seq, item.step, item.obs, plan, item.time, start, done,
                          bool(late) if late is not None else done > deadline)
        for callback in self.on_plan:
            callback(event)
        return done
