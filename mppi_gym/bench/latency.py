"""The latency table (``mppi-gym bench --table``): what one planning step costs, and its floor.

For each task, engine and K (at the task's own T and the planner's substeps) a row holds the
median and p99 of three timings, each over the same planner models (the agent's
domain-randomized variants), taken in turns call by call so that a shared machine's drift moves
all three alike:

- ``act``: ``MPPIAgent.act(obs)``, a whole MPPI iteration, the world stepping with each action
  between calls (untimed) as in an episode;
- ``rollout``: the agent's engine alone, ``engine.rollout(state, controls)`` of the state
  and sampled controls that act call planned from;
- ``floor``: the least any code can spend on those rollouts with that simulator. For
  ``mujoco`` a raw ``mujoco.rollout`` of the same variants, state and controls on the same
  threads, outputs preallocated and checks skipped; for ``warp`` a plain MuJoCo Warp graph
  (``put_model`` of variant 0 with the engine's solver iterations, ``make_data`` of K worlds,
  the horizon's ``mujoco_warp.step`` calls captured once and replayed, one random control per
  world). Both run the physics steps the planner needs: T x substeps, plus the one step whose
  sensors read the last state (the cost of step t reads x_{t+1}).

``act / floor`` is what the planner costs over the simulator: sampling, the cost, the update and
the host round trip. :func:`write_markdown` makes LATENCY.md from every table JSON in a folder.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

import mppi_gym
from mppi_gym.bench.agents import agent_config
from mppi_gym.bench.timing import close_row
from mppi_gym.bench.variants import EngineVariant, as_engine_input, block
from mppi_gym.engines import State

__all__ = [
    "TABLE_KS",
    "MujocoFloor",
    "TimingBudget",
    "latency_row",
    "warp_floor",
    "write_markdown",
]

TABLE_KS = (256, 1024, 4096)


@dataclasses.dataclass(frozen=True)
class TimingBudget:
    """How long a row's timings run: its three calls (act, rollout, floor) take turns, at least
    ``min_calls`` rounds, then more until ``seconds`` have passed or ``max_calls`` rounds were
    made (p99 needs about 100)."""

    seconds: float = 10.0
    min_calls: int = 10
    max_calls: int = 200
    warmup: int = 3


def timed_calls(fn: Callable[[], Any], budget: TimingBudget) -> list[float]:
    """Milliseconds of each call of ``fn`` (which must wait for its own results)."""
    times: list[float] = []
    began = time.perf_counter()
    while len(times) < budget.max_calls and (
            len(times) < budget.min_calls or time.perf_counter() - began < budget.seconds):
        start = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - start))
    return times


def summary_ms(times_ms: Sequence[float]) -> dict[str, Any]:
    """``median_ms``, ``p99_ms`` (the largest time when there are fewer than 100) and ``n``."""
    arr = np.asarray(times_ms, dtype=float)
    return {"median_ms": float(np.median(arr)), "p99_ms": float(np.percentile(arr, 99)),
            "min_ms": float(arr.min()), "n": int(arr.size)}


# --------------------------------------------------------------------------- floors


class MujocoFloor:
    """A raw ``mujoco.rollout`` of K rollouts (variant k mod V) on ``nthread`` threads into
    preallocated outputs, checks skipped: the least MuJoCo C can spend on a plan's rollouts.

    :meth:`load` (untimed) takes what one plan rolled out: the state and its (K, T, nu)
    controls, each held ``substeps`` physics steps and the last one a step more (the engine's
    T x substeps + 1 steps, so the same contacts); calling the floor rolls them out.
    """

    def __init__(self, variants: Sequence[mujoco.MjModel], k: int, horizon: int,
                 substeps: int, nthread: int) -> None:
        from mujoco import rollout

        self.models = [variants[i % len(variants)] for i in range(k)]
        m = self.models[0]
        self.substeps, self.nstep = substeps, horizon * substeps + 1
        self.datas = [mujoco.MjData(m) for _ in range(nthread)]
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.scratch = mujoco.MjData(m)
        nstate = mujoco.mj_stateSize(m, self.spec)
        self.x0 = np.empty((k, nstate))
        self.controls = np.empty((k, self.nstep, m.nu))
        self.out_state = np.empty((k, self.nstep, nstate))
        self.out_sensors = np.empty((k, self.nstep, m.nsensordata))
        self.runner = rollout.Rollout(nthread=nthread) if nthread > 1 else None
        self.rollout = rollout.rollout

    def load(self, state: State, controls: np.ndarray) -> None:
        """Roll out (K, T, nu) ``controls`` from ``state`` on the next calls."""
        m, d = self.models[0], self.scratch
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = state.qpos, state.qvel
        mujoco.mj_getState(m, d, self.x0[0], self.spec)
        self.x0[1:] = self.x0[0]
        per_step = np.repeat(np.asarray(controls, dtype=np.float64), self.substeps, axis=1)
        self.controls[:, :-1] = per_step
        self.controls[:, -1] = per_step[:, -1]

    def __call__(self) -> None:
        kwargs = dict(initial_state=self.x0, control=self.controls, state=self.out_state,
                      sensordata=self.out_sensors, skip_checks=True, nstep=self.nstep)
        if self.runner is not None:
            self.runner.rollout(self.models, self.datas, **kwargs)
        else:
            self.rollout(self.models, self.datas[0], **kwargs)


def warp_floor(variants: Sequence[mujoco.MjModel], k: int, horizon: int, substeps: int,
               state: State, nconmax: int, njmax: int, device: Any) -> Callable[[], None]:
    """A plain MuJoCo Warp graph on ``device``: K worlds of variant 0, ``horizon x substeps``
    steps and one forward pass captured once (on CUDA); the call replays it and waits."""
    import mujoco_warp as mjw
    import warp as wp

    m0 = variants[0]
    with wp.ScopedDevice(device):
        model = mjw.put_model(m0)
        data = mjw.make_data(m0, nworld=k, nconmax=nconmax, njmax=njmax)
        qpos = np.tile(np.asarray(state.qpos, np.float32), (k, 1))
        qvel = np.tile(np.asarray(state.qvel, np.float32), (k, 1))
        low, high = m0.actuator_ctrlrange[:, 0], m0.actuator_ctrlrange[:, 1]
        ctrl = np.random.default_rng(0).uniform(low, high, size=(k, m0.nu)).astype(np.float32)
        data.qpos.assign(qpos)
        data.qvel.assign(qvel)
        data.ctrl.assign(ctrl)

        def steps() -> None:
            for _ in range(horizon * substeps):
                mjw.step(model, data)
            mjw.forward(model, data)

        graph = None
        if device.is_cuda:
            steps()  # kernels load before a capture
            wp.synchronize_device(device)
            with wp.ScopedCapture(device=device) as capture:
                steps()
            graph = capture.graph

    def call() -> None:
        with wp.ScopedDevice(device):
            if graph is not None:
                wp.capture_launch(graph)
            else:
                steps()
            wp.synchronize_device(device)

    return call


# --------------------------------------------------------------------------- one row


def latency_row(env_id: str, variant: EngineVariant, k: int, budget: TimingBudget,
                seed: int = 0) -> dict[str, Any]:
    """One (task, engine, K) row of the table; an error goes into the row, not up."""
    row: dict[str, Any] = {"env_id": env_id, "engine": variant.engine, "variant": variant.label,
                           "K": k}
    agent = env = None
    failure: Exception | None = None
    try:
        from mppi_gym.agents import MPPIAgent

        task = mppi_gym.make_task(env_id)
        config = agent_config(task.mppi, k)
        settings = variant.settings(task.planner.engine(variant.engine))
        row.update(T=config.horizon, V=config.num_variants,
                   iterations=getattr(config, "iterations", 1),
                   settings=dataclasses.asdict(settings))
        agent = MPPIAgent(task, config, engine=variant.engine, settings=settings)
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        agent.act(obs)  # compiles
        if agent.last is None:
            raise RuntimeError("MPPIAgent.act left no diagnostics (agent.last is None)")
        engine = agent.engine
        # The engine's own step counts: a task's planner may take other substeps than its world.
        horizon, substeps = engine.horizon, engine.substeps
        nstep = horizon * substeps + 1
        floor: Callable[[], None] | None = None
        mujoco_floor: MujocoFloor | None = None
        if variant.engine == "mujoco":
            floor = mujoco_floor = MujocoFloor(
                engine.variants, k, horizon, substeps, engine.nthread)  # type: ignore[attr-defined]
            row["nthread"] = engine.nthread  # type: ignore[attr-defined]
        elif variant.engine == "warp":
            from mppi_gym.engines.warp.batching import engine_copies

            parts = task.split_obs(obs)
            # The floor's model is the engine's own copy (its solver iterations, the flags
            # MuJoCo Warp takes), so both solve alike.
            solver_models = engine_copies(
                engine.variants, settings.iterations, settings.ls_iterations)  # type: ignore
            floor = warp_floor(solver_models, k, horizon, substeps,
                               State(np.asarray(parts.qpos), np.asarray(parts.qvel)),
                               engine.nconmax, engine.njmax,  # type: ignore[attr-defined]
                               engine.device)  # type: ignore[attr-defined]
        # The three timings interleaved call by call, so that a machine whose speed drifts
        # (shared, throttled) moves all three alike and their ratios stay fair; the bare
        # rollout and the mujoco floor roll out what that act call did (its state and sampled
        # controls), so that all three meet the same contacts.
        act_ms: list[float] = []
        bare_ms: list[float] = []
        floor_ms: list[float] = []
        began = time.perf_counter()
        rounds = 0
        while rounds < budget.max_calls + budget.warmup and (
                rounds < budget.min_calls + budget.warmup
                or time.perf_counter() - began < budget.seconds):
            parts = task.split_obs(obs)
            state = State(np.asarray(parts.qpos), np.asarray(parts.qvel))
            start = time.perf_counter()
            action = agent.act(obs)
            elapsed = 1e3 * (time.perf_counter() - start)
            controls = as_engine_input(variant.engine, np.asarray(agent.last.controls))
            start = time.perf_counter()
            block(engine.rollout(state, controls))
            bare = 1e3 * (time.perf_counter() - start)
            if mujoco_floor is not None:
                mujoco_floor.load(state, np.asarray(controls))
            floored = [] if floor is None else timed_calls(floor, TimingBudget(0.0, 1, 1))
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs, _ = env.reset(seed=seed)
            rounds += 1
            if rounds <= budget.warmup:  # the floor's first calls settle its caches
                began = time.perf_counter()
                continue
            act_ms.append(elapsed)
            bare_ms.append(bare)
            floor_ms += floored
        row.update(substeps=substeps, physics_steps=nstep)
        row["act"] = summary_ms(act_ms)
        row["rollout"] = summary_ms(bare_ms)
        if floor is not None:
            row["floor"] = summary_ms(floor_ms)
            row["act_over_floor"] = row["act"]["median_ms"] / row["floor"]["median_ms"]
            row["rollout_over_floor"] = row["rollout"]["median_ms"] / row["floor"]["median_ms"]
        row["act_hz"] = 1e3 / row["act"]["median_ms"]
    except Exception as err:  # one failing row must not cost the others
        failure = err
    finally:
        close_row(row, failure, agent, env)
    return row


def row_line(row: dict[str, Any]) -> str:
    """One progress line: ``PointNav-v0 mujoco K=256 act 21.3 (p99 25.0) floor 19.9 ...``."""
    head = f"{row['env_id'].split('/')[-1]:<22} {row['variant']:<8} K={row['K']:<5}"
    if "error" in row:
        return f"{head} ERROR {row['error'][:160]}"
    act, bare = row["act"], row["rollout"]
    text = (f"{head} act {act['median_ms']:8.2f} (p99 {act['p99_ms']:7.2f}) rollout "
            f"{bare['median_ms']:8.2f}")
    if "floor" in row:
        text += (f" floor {row['floor']['median_ms']:8.2f}  act/floor "
                 f"{row['act_over_floor']:.3f}")
    return text


# --------------------------------------------------------------------------- LATENCY.md


def _machine(doc: dict[str, Any]) -> str:
    machine = doc.get("machine", {})
    where = machine.get("gpu") or f"{machine.get('cpu', '?')}, {machine.get('cores', '?')} cores"
    versions = machine.get("versions", {})
    return (f"{where}; mujoco {versions.get('mujoco')}, mujoco-warp "
            f"{versions.get('mujoco-warp')}, jax {versions.get('jax')}")


def write_markdown(folder: str | Path, out: str | Path | None = None) -> Path:
    """LATENCY.md from every table JSON (a top-level ``latency`` list) in ``folder``."""
    folder = Path(folder)
    path = Path(out) if out is not None else folder / "LATENCY.md"
    lines = [
        "# Planning latency: task x engine x K",
        "",
        "Generated by `mppi-gym bench --table` from the JSON files beside it; do not edit. "
        "Per row: the median and p99 (ms) of a whole MPPI iteration (`act`), of the agent's "
        "engine alone (`rollout`) and of the floor: a raw `mujoco.rollout` of the same "
        "variants on the same threads (mujoco rows) or a plain MuJoCo Warp graph (warp rows), "
        "each over the same physics steps (T x substeps + 1: the last step's sensors read "
        "x_T); the mujoco floor rolls out the same controls as the engine, the warp floor "
        "holds one random control per world. "
        "act/floor is what the planner adds to the simulator. p99 is the largest time where n "
        "< 100.",
        "",
        "| task | engine | K | T x sub | act median | act p99 | rollout median | rollout p99 "
        "| floor median | floor p99 | act/floor | Hz | n | machine, versions | date | file |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for json_path in sorted(folder.glob("*.json")):
        doc = json.loads(json_path.read_text())
        for row in doc.get("latency", []):
            if "error" in row:
                lines.append(f"| {row['env_id']} | {row['variant']} | {row['K']} | error: "
                             f"{row['error'][:80]} |" + " |" * 12 + f" {json_path.name} |")
                continue
            floor = row.get("floor", {})

            def cell(x: Any) -> str:
                return "-" if x is None else f"{x:.2f}"

            ratio = row.get("act_over_floor")
            lines.append(
                f"| {row['env_id'].split('/')[-1]} | {row['variant']} | {row['K']} | "
                f"{row['T']} x {row['substeps']} | {cell(row['act']['median_ms'])} | "
                f"{cell(row['act']['p99_ms'])} | {cell(row['rollout']['median_ms'])} | "
                f"{cell(row['rollout']['p99_ms'])} | {cell(floor.get('median_ms'))} | "
                f"{cell(floor.get('p99_ms'))} | {'-' if ratio is None else f'{ratio:.3f}'} | "
                f"{row['act_hz']:.0f} | {row['act']['n']} | {_machine(doc)} | "
                f"{doc.get('date', '?')[:10]} | [{json_path.name}]({json_path.name}) |")
    path.write_text("\n".join(lines) + "\n")
    return path
