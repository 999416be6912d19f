#!/usr/bin/env python
"""Where the time of a ``warp`` rollout goes, for a task's planner model, on one CUDA device.

A GPU rollout is latency-bound: K worlds run in parallel, so a rollout costs about
(horizon x substeps) sequential physics steps, each a chain of ~100 small kernels. This script
measures, for the planner copy the agent would build (``MPPIAgent``'s variants and the task's
``planner_options``):

1. ``stages``: one physics step split into MuJoCo Warp's stages (position, sensors, velocity,
   actuation, acceleration, solver, integrator), each captured as its own CUDA graph and replayed;
   median microseconds per stage and the whole step.
2. ``kernels``: every kernel of one eager step with its GPU time (Warp's CUDA activity timing),
   grouped by kernel name, so the sum of kernel time can be set against the step's wall time.
3. ``variants``: the whole engine rollout (``WarpEngine.rollout``: host copies, graph replay,
   overflow check) and the bare graph replay for planner-option variants given on the command
   line as ``name:field=value,field=value`` (MjOption fields, ``disable=<flag>`` /
   ``enable=<flag>`` for mjDSBL_/mjENBL_ names, ``fusestatic=1``, and the engine's
   ``graph_conditional=0``, ``fused_tree=1`` and ``sensor_skip=0``), with the solver's
   iteration statistics.

Example (on the GPU machine)::

    python scripts/profile_warp.py --env mppi_gym/PandaPush-v0 --k 1024 --json $OUT/prof.json \
        --variant cg:solver=1 --variant tol:tolerance=1e-4

``--agent`` adds ``agent_ms``: a whole ``MPPIAgent.act`` against its rollout, its jitted update
and its host transfer, each timed alone. On Warp's CPU device (``--device cpu``) the stages and
kernels sections are skipped (no CUDA graphs there).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import argparse
import collections
import datetime
import json
import shlex
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import mujoco_warp as mjw
import numpy as np
import warp as wp

# The scripts' one parser of WarpEngine arguments (scripts/ is on sys.path when run).
from bench_engines import WARP_COUNTS, WARP_FLAGS, warp_option

from mppi_gym.agents.mppi import planner_variants
from mppi_gym.engines.base import State, apply_options
from mppi_gym.engines.warp import WarpEngine
from mppi_gym.envs import task_for_id
from mppi_gym.evaluation import machine_info

# Variant keys that set the engine rather than the model (over the task's own engine_options):
# buffer sizes, MuJoCo Warp's conditional graph nodes for the solver loop, and whether substeps
# that are not recorded skip the sensors.
ENGINE_KEYS = (*WARP_FLAGS, "sensor_skip", *WARP_COUNTS)


def parse_variant(text: str) -> tuple[str, dict[str, Any]]:
    """``name:field=value,...`` -> (name, {field: value})."""
    name, _, body = text.partition(":")
    if not name or not body:
        raise SystemExit(f"--variant wants name:field=value[,field=value], got {text!r}")
    fields: dict[str, Any] = {}
    for item in body.split(","):
        key, _, value = item.partition("=")
        if not value:
            raise SystemExit(f"--variant {text!r}: {item!r} is not field=value")
        fields[key] = value
    return name, fields


def engine_options(fields: dict[str, Any]) -> dict[str, Any]:
    """The engine arguments among a variant's fields, typed (--agent-variant only: ``outputs``,
    how profile_agent hands the outputs to JAX, and ``command_buffers=0``, the update compiled
    without XLA's CUDA graphs)."""
    out: dict[str, Any] = dict(warp_option(f"{f}={fields[f]}")
                               for f in (*WARP_FLAGS, *WARP_COUNTS) if f in fields)
    if "outputs" in fields:
        out["outputs"] = fields["outputs"]
    if "command_buffers" in fields:  # XLA's CUDA graphs for the jitted update
        out["command_buffers"] = fields["command_buffers"] not in ("0", "")
    return out


def planner_models(env_id: str, fields: dict[str, Any]) -> tuple[list[mujoco.MjModel], Any]:
    """The agent's variants of ``env_id`` (``planner_variants`` for warp), then ``fields``."""
    task = task_for_id(env_id)
    options = dict(fields)
    if "fusestatic" in options:  # this task instance only
        task.planner_compiler = {**task.planner_compiler,
                                 "fusestatic": options.pop("fusestatic") not in ("0", "false")}
    variants, _ = planner_variants(task, task.mppi, WarpEngine.varies_meshes)
    for m in variants:
        for key, value in options.items():
            if key in ("disable", "enable"):
                for flag in value.split("+"):
                    bit = int(getattr(mujoco.mjtDisableBit if key == "disable"
                                      else mujoco.mjtEnableBit, flag))
                    if key == "disable":
                        m.opt.disableflags |= bit
                    else:
                        m.opt.enableflags |= bit
            else:
                current = getattr(m.opt, key)
                apply_options(m, {key: type(current)(float(value)) if not isinstance(
                    current, np.ndarray) else float(value)})
    return variants, task


def start_state(env_id: str, seed: int, steps: int, device: str | None) -> State:
    """The world's state after ``steps`` MPPI steps (task defaults, warp engine) from reset."""
    import gymnasium as gym

    from mppi_gym.agents.mppi import MPPIAgent

    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    if steps > 0:
        agent = MPPIAgent(env_id, engine="warp", device=device)
        for _ in range(steps):
            obs, *_ = env.step(agent.act(obs))
        agent.close()
    parts = env.unwrapped.task.split_obs(obs)
    env.close()
    return State(qpos=np.asarray(parts.qpos), qvel=np.asarray(parts.qvel))


def random_controls(model: mujoco.MjModel, k: int, t: int, sigma: float,
                    seed: int) -> np.ndarray:
    """(K, T, nu) like the agent's samples around a zero plan: N(0, sigma), clipped to the
    control ranges of limited actuators (ctrlrange is 0 0 on the others)."""
    rng = np.random.default_rng(seed)
    limited = model.actuator_ctrllimited.astype(bool)
    low = np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf)
    high = np.where(limited, model.actuator_ctrlrange[:, 1], np.inf)
    return np.clip(rng.normal(0.0, sigma, size=(k, t, model.nu)), low, high).astype(np.float32)


def median_us(fn: Callable[[], None], repeats: int, sync: Callable[[], None]) -> float:
    """Median wall microseconds of ``fn`` followed by ``sync``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        sync()
        times.append((time.perf_counter() - t0) * 1e6)
    return statistics.median(times)


def graph_of(fn: Callable[[], None], device: Any) -> Any:
    fn()  # build and load every kernel first: a capture cannot compile
    wp.synchronize_device(device)
    with wp.ScopedCapture(device=device) as capture:
        fn()
    return capture.graph


def stage_functions(m: Any, d: Any) -> dict[str, Callable[[], None]]:
    """MuJoCo Warp's step, stage by stage, in the order ``mujoco_warp.step`` runs them."""
    integrate = {
        int(mjw.IntegratorType.EULER): mjw.euler,
        int(mjw.IntegratorType.IMPLICITFAST): mjw.implicit,
        int(mjw.IntegratorType.IMPLICIT): mjw.implicit,
        int(mjw.IntegratorType.RK4): mjw.rungekutta4,
    }[int(m.opt.integrator)]
    return {
        "fwd_position": lambda: mjw.fwd_position(m, d, factorize=False),
        "sensor_pos": lambda: mjw.sensor_pos(m, d),
        "fwd_velocity": lambda: mjw.fwd_velocity(m, d),
        "sensor_vel": lambda: mjw.sensor_vel(m, d),
        "fwd_actuation": lambda: mjw.fwd_actuation(m, d),
        "fwd_acceleration": lambda: mjw.fwd_acceleration(m, d, factorize=True),
        "solve": lambda: mjw.solve(m, d),
        "sensor_acc": lambda: mjw.sensor_acc(m, d),
        "integrate": lambda: integrate(m, d),
        "step": lambda: mjw.step(m, d),
        "reset_data": lambda: mjw.reset_data(m, d),
    }


def profile_stages(engine: WarpEngine, repeats: int) -> dict[str, float]:
    m, d, dev = engine._wmodel, engine._wdata, engine.device
    out: dict[str, float] = {}
    with wp.ScopedDevice(dev), engine.tree_passes():
        for name, fn in stage_functions(m, d).items():
            graph = graph_of(fn, dev)
            out[name] = median_us(lambda g=graph: wp.capture_launch(g), repeats,
                                  lambda: wp.synchronize_device(dev))
    return out


def profile_kernels(engine: WarpEngine) -> dict[str, Any]:
    """GPU time of each kernel of one eager step (CUDA activity timing)."""
    m, d, dev = engine._wmodel, engine._wdata, engine.device
    with wp.ScopedDevice(dev), engine.tree_passes():
        mjw.step(m, d)
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
        t0 = time.perf_counter()
        mjw.step(m, d)
        wp.synchronize_device(dev)
        wall = (time.perf_counter() - t0) * 1e6
        results = wp.timing_end()
    by_name: dict[str, list[float]] = collections.defaultdict(list)
    for r in results:
        by_name[r.name].append(r.elapsed * 1e3)  # ms -> us
    rows = sorted(((sum(v), len(v), k) for k, v in by_name.items()), reverse=True)
    return {
        "eager_wall_us": wall,
        "activities": len(results),
        "gpu_sum_us": sum(r.elapsed for r in results) * 1e3,
        "by_name": [{"name": k, "count": n, "us": round(s, 2)} for s, n, k in rows],
    }


def profile_variant(env_id: str, fields: dict[str, Any], k: int, device: str | None,
                    repeats: int, state: State) -> dict[str, Any]:
    model_fields = {f: v for f, v in fields.items() if f not in ENGINE_KEYS}
    variants, task = planner_models(env_id, model_fields)
    cfg = task.mppi
    t0 = time.perf_counter()
    engine_kwargs = {**task.engine_options.get("warp", {}), **engine_options(fields)}
    engine = WarpEngine(variants, k, cfg.horizon, task.substeps, device=device, **engine_kwargs)
    if "sensor_skip" in fields:
        engine._skip_unrecorded_sensors = fields["sensor_skip"] not in ("0", "")
        engine._capture()
    build_s = time.perf_counter() - t0
    controls = random_controls(variants[0], k, cfg.horizon, float(np.mean(cfg.sigma)), 0)
    engine.rollout(state, controls)
    dev = engine.device
    row: dict[str, Any] = {
        "fields": fields, "engine_options": engine_kwargs, "build_s": round(build_s, 2),
        "nconmax": engine.nconmax, "njmax": engine.njmax, "nbody": variants[0].nbody,
        "cuda_graph": engine.uses_cuda_graph,
    }
    row["rollout_ms"] = median_us(lambda: engine.rollout(state, controls), repeats,
                                  lambda: None) / 1e3
    usage = engine.usage
    row["usage"] = None if usage is None else usage.__dict__
    if engine.uses_cuda_graph:
        row["graph_replay_ms"] = median_us(lambda: wp.capture_launch(engine._graph), repeats,
                                           lambda: wp.synchronize_device(dev)) / 1e3
        steps = cfg.horizon * task.substeps
        row["per_physics_step_us"] = row["graph_replay_ms"] * 1e3 / steps
    row["engine"] = engine
    return row


def profile_agent(env_id: str, k: int, device: str | None, repeats: int, seed: int,
                  options: dict[str, Any] | None = None,
                  hlo: Path | None = None) -> dict[str, float]:
    """Median ms of one ``MPPIAgent.act`` and of its parts, each timed alone.

    ``act`` is the whole call. Then the same work step by step, with a clock read between
    steps: ``load_controls`` (wait for JAX's samples, copy them into the graph's buffer),
    ``graph`` (replay and wait for Warp's stream), ``overflow_check``, ``import`` (the three
    output buffers as JAX arrays), ``update_dispatch`` and ``update_wait`` (the jitted update
    queued, then finished) and ``host_transfer`` (the packed action to the host). Last, ways
    to move the packed action to the host, each on a fresh update result: ``get_*``.
    ``update_noop`` is a jitted function of the same arguments that does almost nothing (the
    dispatch floor), ``update_native`` the update on JAX-owned copies of the trajectory.
    ``hlo``: where to write the compiled update (XLA's optimized HLO), to count its kernels.
    """
    import dataclasses

    import gymnasium as gym
    import jax
    import jax.numpy as jnp

    from mppi_gym.agents.mppi import MPPIAgent, jit_update

    task = task_for_id(env_id)
    config = dataclasses.replace(task.mppi, num_samples=k)
    options = dict(options or {})
    outputs = options.pop("outputs", "dlpack")
    command_buffers = options.pop("command_buffers", None)
    agent = MPPIAgent(task, config, engine="warp", device=device, **options)
    engine = agent.engine
    if command_buffers is not None:
        (jdev,) = agent._noise.devices()
        agent._update = jit_update(agent._update_fn, jdev, command_buffers=command_buffers)
    # Candidate: the output buffers imported through DLPack once, and each rollout's arrays
    # made by one jitted copy of them (fresh arrays, one dispatch, no DLPack per call).
    kept_views = engine._import_outputs()
    copy_outputs = jax.jit(lambda traj: jax.tree.map(jnp.copy, traj))
    if outputs == "copy":
        engine._import_outputs = lambda: copy_outputs(kept_views)  # type: ignore[method-assign]
    elif outputs != "dlpack":
        raise SystemExit(f"outputs must be dlpack or copy, got {outputs!r}")
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    for _ in range(5):
        obs, *_ = env.step(agent.act(obs))
    times: dict[str, list[float]] = collections.defaultdict(list)
    for _ in range(repeats):
        t0 = time.perf_counter()
        action = agent.act(obs)
        times["act"].append(time.perf_counter() - t0)
        obs, *_ = env.step(action)
    parts = task.split_obs(obs)
    state = State(parts.qpos, parts.qvel)
    slot = agent._plans[0]
    goal = jnp.asarray(parts.goal)
    args = (slot.controls, goal, slot.beta, agent._noise)

    def clock(name: str, t_prev: float) -> float:
        now = time.perf_counter()
        times[name].append(now - t_prev)
        return now

    for _ in range(repeats):
        t = time.perf_counter()
        traj = engine.rollout(state, slot.controls)
        t = clock("rollout", t)
        with wp.ScopedDevice(engine.device):
            engine._state_host_np[: engine.model.nq] = state.qpos
            engine._state_host_np[engine.model.nq:] = state.qvel
            engine._load_controls(slot.controls)
            t = clock("load_controls", t)
            if engine.uses_cuda_graph:
                wp.capture_launch(engine._graph)
            else:  # Warp's CPU device
                engine._run_horizon()
            wp.synchronize_stream(engine.device)
            t = clock("graph", t)
        engine._check_overflow()
        t = clock("overflow_check", t)
        traj = engine._import_outputs()
        t = clock("import", t)
        out = agent._update(traj, *args)
        t = clock("update_dispatch", t)
        jax.block_until_ready(out)
        t = clock("update_wait", t)
        jax.device_get(out["host"])
        clock("host_transfer", t)

    # Other ways to hand the outputs to JAX: one buffer through DLPack, and the arrays imported
    # once with a jitted copy of them per call (fresh arrays without DLPack).
    for _ in range(repeats):
        t = time.perf_counter()
        engine._to_jax(engine._sens_out)
        clock("import_one", t)
    jax.block_until_ready(copy_outputs(kept_views))
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(copy_outputs(kept_views))
        clock("import_jit_copy", t)
    if hlo is not None:
        hlo.parent.mkdir(parents=True, exist_ok=True)
        hlo.write_text(agent._update.lower(traj, *args).compile().as_text())
    noop = jax.jit(lambda tr, c, g, b, n: {"host": tr.qpos[0, 0, :4] + b, "next": c})
    native = copy_outputs(traj)
    for name, fn, inputs in (("update_noop", noop, traj), ("update_native", agent._update,
                                                            native)):
        jax.block_until_ready(fn(inputs, *args))
        for _ in range(repeats):
            t = time.perf_counter()
            jax.block_until_ready(fn(inputs, *args))
            clock(name, t)

    # Ways to get the packed action to the host, each timed from a finished update.
    def via_numpy(x: Any) -> None:
        np.asarray(x)

    pinned = wp.zeros(out["host"].shape[0], dtype=float, device="cpu",
                      pinned=engine.device.is_cuda)

    def via_warp(x: Any) -> None:
        with wp.ScopedDevice(engine.device):
            wp.copy(pinned, wp.from_jax(x))
            wp.synchronize_stream(engine.device)
        pinned.numpy()

    methods: dict[str, Any] = {"get_device_get": jax.device_get, "get_numpy": via_numpy,
                               "get_warp_pinned": via_warp}
    for name, fn in methods.items():
        try:
            for _ in range(repeats):
                out = agent._update(traj, *args)
                jax.block_until_ready(out)
                t = time.perf_counter()
                fn(out["host"])
                clock(name, t)
        except Exception as err:  # keep the others
            print(f"{name}: {err!r}", flush=True)
    # The update writing the packed action straight into pinned host memory (XLA's memory
    # kinds), so that no separate device-to-host transfer follows it.
    try:
        (jdev,) = out["host"].devices()
        pinned_update = jit_update(agent._update_fn, jdev, pinned=True)
        jax.block_until_ready(pinned_update(traj, *args))
        for _ in range(repeats):
            t = time.perf_counter()
            res = pinned_update(traj, *args)
            np.asarray(res["host"])
            clock("update_pinned_host_and_get", t)
    except Exception as err:
        print(f"pinned_host update: {err!r}", flush=True)
    # The copy started as soon as the update is queued, waited for after it has finished.
    for _ in range(repeats):
        out = agent._update(traj, *args)
        out["host"].copy_to_host_async()
        jax.block_until_ready(out)
        t = time.perf_counter()
        np.asarray(out["host"])
        clock("get_async_early", t)
    agent.close()
    env.close()
    return {name: 1e3 * statistics.median(v) for name, v in times.items()}


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="mppi_gym/PandaPush-v0")
    p.add_argument("--k", type=int, default=1024)
    p.add_argument("--device", default=None, help="Warp device (default CUDA)")
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--warm-steps", type=int, default=40,
                   help="MPPI steps before the profiled state (default 40: the stick at the block)")
    p.add_argument("--variant", action="append", default=[], metavar="NAME:FIELD=VALUE,...")
    p.add_argument("--no-stages", dest="stages", action="store_false")
    p.add_argument("--agent", action="store_true",
                   help="also time MPPIAgent.act and its parts (rollout, update, transfer)")
    p.add_argument("--agent-variant", action="append", default=[],
                   metavar="NAME:OPTION=VALUE,...",
                   help="with --agent, also time an agent built with these engine options "
                        "(graph_conditional, fused_tree: 0/1; nconmax, njmax, iterations, "
                        "ls_iterations: ints)")
    p.add_argument("--json", type=Path, required=True)
    args = p.parse_args(argv)

    doc: dict[str, Any] = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": shlex.join([sys.executable, *sys.argv]),
        "machine": machine_info(), "env": args.env, "k": args.k, "variants": {},
    }

    def write() -> None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1, default=str))

    state = start_state(args.env, args.seed, args.warm_steps, args.device)
    doc["state_qpos"] = np.asarray(state.qpos).tolist()
    specs = [("base", {})] + [parse_variant(v) for v in args.variant]
    for i, (name, fields) in enumerate(specs):
        try:
            row = profile_variant(args.env, fields, args.k, args.device, args.repeats, state)
        except Exception as err:  # keep going: one bad variant must not lose the others
            doc["variants"][name] = {"fields": fields, "error": repr(err)}
            print(f"{name}: {err!r}", flush=True)
            write()
            continue
        engine = row.pop("engine")
        if args.stages and engine.uses_cuda_graph and i == 0:
            doc["stages_us"] = profile_stages(engine, args.repeats)
            try:
                doc["kernels"] = profile_kernels(engine)
            except Exception as err:  # CUDA activity timing needs CUPTI
                doc["kernels"] = {"error": repr(err)}
        engine.close()
        doc["variants"][name] = row
        print(f"{name:>14}: rollout {row['rollout_ms']:.2f} ms, replay "
              f"{row.get('graph_replay_ms', float('nan')):.2f} ms, iterations "
              f"{row['usage']['solver_iterations_mean']:.2f} mean "
              f"{row['usage']['solver_iterations_max']} max", flush=True)
        write()
    if args.agent:
        agents: list[tuple[str, dict[str, Any]]] = [("base", {})]
        agents += [parse_variant(v) for v in args.agent_variant]
        doc["agent_ms"] = {}
        for name, fields in agents:
            options = engine_options(fields)
            try:
                hlo = args.json.with_name(f"{args.json.stem}_update_{name}.hlo.txt")
                doc["agent_ms"][name] = {"engine_options": options, **profile_agent(
                    args.env, args.k, args.device, args.repeats, args.seed, options, hlo)}
            except Exception as err:
                doc["agent_ms"][name] = {"engine_options": options, "error": repr(err)}
            print(f"agent {name} [ms]:", {k: round(v, 2) if isinstance(v, float) else v
                                          for k, v in doc["agent_ms"][name].items()}, flush=True)
            write()
    if "stages_us" in doc:
        print("stages [us]:", {k: round(v, 1) for k, v in doc["stages_us"].items()})
    if isinstance(doc.get("kernels"), dict) and "by_name" in doc["kernels"]:
        kern = doc["kernels"]
        print(f"eager step {kern['eager_wall_us']:.0f} us wall, {kern['activities']} "
              f"activities, {kern['gpu_sum_us']:.0f} us GPU")
        for r in kern["by_name"][:25]:
            print(f"  {r['us']:8.1f} us  x{r['count']:<3} {r['name'][:90]}")
    write()


if __name__ == "__main__":
    main()
