"""MuJoCo C engine: ``mujoco.rollout`` on native threads, one MjModel per variant.

The reference engine, and the default on a machine without a GPU. Each rollout k gets the
compiled variant k mod V, so domain randomization costs nothing extra per step.

MuJoCo C warns (``mj_warning``: a NaN, inf or huge state, a full contact buffer, ...) once per
MjData and kind, and ``mujoco.rollout`` resets its MjData for every rollout, so one bad state
warns K times, each printed and appended to MUJOCO_LOG.TXT in the working directory. During a
rollout the engine takes the warnings instead (:func:`counted_warnings`) and hands them over in
:attr:`MujocoEngine.last_warnings`; the agent counts them and says so once.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import functools
import itertools
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mppi_gym.engines.base import Engine, FieldEdits, State, Trajectory
from mppi_gym.engines.model_edits import apply_edits
from mppi_gym.settings import MujocoSettings

# The one process-wide mju_user_warning handler, installed only while some rollout runs (and
# the handler that was there before put back after the last one): nothing is set at import.
_warning_lock = threading.Lock()
_warning_sinks: dict[int, list[str]] = {}
_previous_handler: Any = None


def _on_warning(message: str) -> None:
    # Called by MuJoCo C, from rollout's native threads too, with the GIL held (the bindings
    # take it before calling into Python): appending to a list needs no lock of its own. A
    # warning raised while two rollouts overlap in time counts for both.
    for sink in list(_warning_sinks.values()):
        sink.append(message)
    if _previous_handler is not None:  # a handler the user set keeps getting every message
        _previous_handler(message)


@contextlib.contextmanager
def counted_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo C's warnings into the list yielded instead of printing them and
    writing MUJOCO_LOG.TXT; the handler that was set before is restored (and still called)."""
    global _previous_handler
    sink: list[str] = []
    with _warning_lock:
        if not _warning_sinks:
            _previous_handler = mujoco.get_mju_user_warning()
            mujoco.set_mju_user_warning(_on_warning)
        _warning_sinks[id(sink)] = sink
    try:
        yield sink
    finally:
        with _warning_lock:
            del _warning_sinks[id(sink)]
            if not _warning_sinks:
                mujoco.set_mju_user_warning(_previous_handler)
                _previous_handler = None


def _counting_warnings(rollout: Callable[..., Trajectory]) -> Callable[..., Trajectory]:
    """``rollout`` with MuJoCo's warnings taken into ``engine.last_warnings``."""

    @functools.wraps(rollout)
    def wrapper(self: MujocoEngine, state: State, controls: np.ndarray) -> Trajectory:
        with counted_warnings() as seen:
            traj = rollout(self, state, controls)
        self.last_warnings = tuple(seen)
        return traj

    return wrapper


class MujocoEngine(Engine):
    """Rolls out on CPU threads through ``mujoco.rollout.Rollout``.

    Settings: :class:`~mppi_gym.settings.MujocoSettings` (``nthread``: worker threads, default
    one per CPU core).

    With ``groups`` G > 1 (several episodes in one call) the G x Kg rollouts go to the thread
    pool as one batch: group 0 rolls out on the variants passed in (edited in place, as with
    one group), groups 1..G-1 on copies of their own (G x V MjModels in all), row g Kg + k on
    group g's variant k mod V, each row from its group's start state. A time budget
    (``budget_ms``) leaves out a tail of the rows, whole groups at the end, so it takes one
    group only.

    Attributes:
        last_warnings: MuJoCo C's warnings during the last rollout, one per rollout and kind
            (e.g. K times "Nan, Inf or huge value in QVEL ..." from one bad state).
    """

    name = "mujoco"
    Settings = MujocoSettings
    settings: MujocoSettings
    supports_groups = True
    last_warnings: tuple[str, ...] = ()

    def __init__(
        self,
        variants: Sequence[mujoco.MjModel],
        num_samples: int,
        horizon: int,
        substeps: int = 1,
        settings: MujocoSettings | None = None,
        *,
        groups: int = 1,
    ) -> None:
        super().__init__(variants, num_samples, horizon, substeps, settings, groups=groups)
        if self.groups > 1 and self.settings.budget_ms is not None:
            raise ValueError(f"a rollout budget (budget_ms={self.settings.budget_ms}) leaves out "
                             f"the last rows, whole episodes of the groups={self.groups}; plan "
                             "one episode per call (groups=1) with a budget")
        self.nthread = self.settings.nthread or os.cpu_count() or 1
        self.check_memory()
        k = self.num_samples
        v, kg = len(self.variants), self.group_size
        # Each group's V variants: group 0 the caller's, the others copies of their own.
        self._group_models = [self.variants] + [
            [m.__copy__() for m in self.variants] for _ in range(1, self.groups)]
        self._models = [self._group_models[i // kg][(i % kg) % v] for i in range(k)]
        self._datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self._scratch = mujoco.MjData(self.model)
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._nstate = mujoco.mj_stateSize(self.model, self._spec)
        # One physics step more than the horizon: its sensors, computed before it integrates,
        # read the state the last control produced (the cost of step t reads x_{t+1}).
        nstep = self.horizon * self.substeps + 1
        self._nstep = nstep
        self._state = np.zeros((k, nstep, self._nstate))
        self._sensordata = np.zeros((k, nstep, self.model.nsensordata))
        self._runner = (mj_rollout.Rollout(nthread=self.nthread)
                        if self.nthread > 1 and self.settings.budget_ms is None else None)
        # A time budget needs a look at the clock between slices: the engine's own threads,
        # each rolling out on its own (a slice through rollout's pool costs a pool-wide
        # hand-off, ~0.7 ms each on a 2-core VM; benchmarks/NOTES.md).
        self._workers: list[mj_rollout.Rollout] = []
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        if self.settings.budget_ms is not None:
            self._workers = [mj_rollout.Rollout(nthread=0) for _ in range(self.nthread)]
            if self.nthread > 1:
                self._pool = concurrent.futures.ThreadPoolExecutor(self.nthread - 1)
        # Every rollout's start state, one row each: without rollout's checks (below) a single
        # row is not broadcast.
        self._x0 = np.zeros((k, self._nstate))
        # State vector layout of mjSTATE_FULLPHYSICS: time, qpos, qvel, act, ...
        self._qpos = slice(1, 1 + self.model.nq)
        self._qvel = slice(1 + self.model.nq, 1 + self.model.nq + self.model.nv)
        # Simulated time after each physics step of an undisturbed rollout. MuJoCo resets a
        # simulation whose qpos, qvel or qacc blows up (mj_checkPos/Vel/Acc), time included:
        # the only trace a reset leaves in the recorded states.
        timestep = np.array([m.opt.timestep for m in self._models])
        self._times = timestep[:, None] * np.arange(1, nstep + 1)[None, :]
        self._time_tolerance = 0.5 * timestep[:, None]

    def memory_estimate(self) -> int:
        # Full physics states and sensors of every physics step (the horizon's and the one
        # that reads the last state's sensors), and the controls repeated over them, float64.
        m = self.model
        nstate = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        steps = self.num_samples * (self.horizon * self.substeps + 1)
        return 8 * steps * (nstate + m.nsensordata + m.nu)

    def initial_state(self, state: State) -> np.ndarray:
        """(nstate,) full physics state vector with ``state``'s qpos and qvel, zero time and act."""
        d = self._scratch
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = state.qpos
        d.qvel[:] = state.qvel
        out = np.empty(self._nstate)
        mujoco.mj_getState(self.model, d, out, self._spec)
        return out

    def initial_states(self, state: State) -> np.ndarray:
        """(1, nstate) for one state, or (K, nstate), each row its group's, for one state per
        group (qpos (G, nq), qvel (G, nv))."""
        if np.ndim(state.qpos) == 1:
            return self.initial_state(state)[None]
        per_group = np.stack([self.initial_state(State(q, v))
                              for q, v in zip(state.qpos, state.qvel, strict=True)])
        return np.repeat(per_group, self.group_size, axis=0)

    @_counting_warnings
    def rollout(self, state: State, controls: np.ndarray) -> Trajectory:
        """Roll ``controls`` (K, T, nu) out of ``state``: one (qpos (nq,), qvel (nv,)) for all
        rows, or one per group (qpos (G, nq), qvel (G, nv)); see :class:`Trajectory`."""
        self.check_inputs(state, controls)
        x0 = self.initial_states(state)
        u = np.asarray(controls, dtype=np.float64)
        if self.substeps > 1:
            u = np.repeat(u, self.substeps, axis=1)
        # The last control held for the extra physics step, whose sensors read x_T.
        u = np.ascontiguousarray(np.concatenate([u, u[:, -1:]], axis=1))
        budget = self.settings.budget_ms
        rolled = None
        if budget is None:
            self._roll(0, self.num_samples, x0, u)
        else:
            rolled = self._roll_within(budget * 1e-3, x0, u)
        # The state after the last physics step of each control step, and the sensors MuJoCo
        # computed at that state (during the next physics step, before it integrates). Views,
        # not copies: like every engine's, the result lives in buffers the next rollout
        # overwrites.
        sub = self.substeps
        states = self._state[:, sub - 1:-1:sub]
        reset = np.abs(self._state[:, :, 0] - self._times) > self._time_tolerance
        if rolled is not None:
            reset &= rolled[:, None]  # rows left out hold another rollout's times
        return Trajectory(
            qpos=states[..., self._qpos],
            qvel=states[..., self._qvel],
            sensordata=self._sensordata[:, sub::sub],
            layout=self.layout,
            diverged=reset.any(axis=1),
            rolled=rolled,
        )

    def _roll(self, start: int, stop: int, x0: np.ndarray, u: np.ndarray) -> None:
        """Roll out samples start..stop-1 into their rows of the output buffers."""
        np.copyto(self._x0[start:stop], x0)
        # Without rollout's checks (Python, per model and buffer, on every call): the buffers
        # are the engine's own and the controls passed check_inputs, so every shape and dtype
        # is already right.
        kwargs = dict(
            initial_state=self._x0[start:stop],
            control=u[start:stop],
            # Row slices of C-ordered buffers are contiguous views: rollout writes into them.
            state=self._state[start:stop],
            sensordata=self._sensordata[start:stop],
            nstep=self._nstep,
            skip_checks=True,
        )
        models = self._models[start:stop]
        if self._runner is not None:
            self._runner.rollout(models, self._datas, **kwargs)
        else:
            mj_rollout.rollout(models, self._datas[0], **kwargs)

    def _roll_within(self, budget_s: float, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Roll out the samples slice by slice, in order, on the engine's threads; a thread
        takes the next slice while, at its own pace so far, it would end within
        ``budget_s`` (its first slice always runs). (K,) bool: the samples rolled out, the
        left-out ones a tail of the sample order."""
        k = self.num_samples
        bounds = np.linspace(0, k, min(self.settings.chunks, k) + 1).astype(int)
        rolled = np.zeros(k, dtype=bool)
        np.copyto(self._x0, x0)  # no singleton expansion without rollout's checks
        deadline = time.perf_counter() + budget_s
        nstep = self._nstep
        slices = itertools.count()  # next() is atomic: each slice goes to one thread

        def work(worker: int) -> None:
            runner, data = self._workers[worker], [self._datas[worker]]
            began, done = time.perf_counter(), 0
            while True:
                now = time.perf_counter()
                if done and now + (now - began) / done > deadline:
                    return
                j = next(slices)
                if j >= len(bounds) - 1:
                    return
                a, b = bounds[j], bounds[j + 1]
                # Without rollout's checks: the buffers are the engine's own and the controls
                # passed check_inputs, so every shape is already right.
                runner.rollout(self._models[a:b], data, initial_state=self._x0[a:b],
                               control=u[a:b], state=self._state[a:b],
                               sensordata=self._sensordata[a:b], nstep=nstep,
                               skip_checks=True)
                rolled[a:b] = True
                done += 1

        others = [self._pool.submit(work, w) for w in range(1, self.nthread)] \
            if self._pool is not None else []
        work(0)
        for future in others:
            future.result()
        return rolled

    def set_fields(self, edits: FieldEdits) -> None:
        for models in self._group_models:
            for m in models:
                apply_edits(m, edits)

    def set_group_fields(self, group: int, edits: FieldEdits) -> None:
        self.check_group(group)
        for m in self._group_models[group]:
            apply_edits(m, edits)

    def close(self) -> None:
        if self._runner is not None:
            self._runner.close()
            self._runner = None
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        for worker in self._workers:
            worker.close()
        self._workers = []
