"""``mppi-gym profile``: where the time of a task's ``warp`` rollout and MPPI iteration goes.

A GPU rollout is latency-bound: K worlds run in parallel, so a rollout costs about
(horizon x substeps) sequential physics steps, each a chain of small kernels. For the planner
copy an agent of the task would build, this measures (public engine and agent calls only):

- ``stages_us``: one physics step split into MuJoCo Warp's stages (position, sensors, velocity,
  actuation, acceleration, solver, integration), each captured as its own CUDA graph (CUDA only);
- ``kernels``: every kernel of one eager step with its GPU time (CUDA activity timing);
- ``variants``: per engine-settings variant (``NAME:KEY=VALUE,...`` over the task's
  ``WarpSettings``), the whole rollout, its stages (``WarpEngine.stage_timer``) and the bare
  graph replay (``launch`` + ``synchronize``), with the buffer use and solver iterations;
- ``agent_ms`` (``--agent``): ``MPPIAgent.act`` and its stages (``MPPIAgent.stage_timer``:
  rollout, update, host; inside the rollout, the engine's own stages), per variant.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import shlex
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mppi_gym.bench.agents import agent_config
from mppi_gym.bench.timing import time_calls
from mppi_gym.reports.provenance import machine_info, now_utc
from mppi_gym.reports.report import output_path, write_json
from mppi_gym.settings import WarpSettings, replace_from_strings

__all__ = ["add_profile_command", "profile_agent", "profile_engine"]


def _median_ms(samples: Sequence[float]) -> float:
    return 1e3 * statistics.median(samples)


class StageClock:
    """A stage timer (``engine.stage_timer`` / ``agent.stage_timer``) that keeps every
    duration by stage name."""

    def __init__(self) -> None:
        self.samples: dict[str, list[float]] = collections.defaultdict(list)

    def __call__(self, stage: str, seconds: float) -> None:
        self.samples[stage].append(seconds)

    def medians_ms(self, prefix: str = "") -> dict[str, float]:
        return {prefix + name: _median_ms(v) for name, v in self.samples.items()}


def _timed_ms(fn: Callable[[], Any], repeats: int) -> float:
    return statistics.median(time_calls(fn, repeats))


def _warp_engine(task: Any, k: int, settings: WarpSettings) -> Any:
    from mppi_gym.engines.warp import WarpEngine

    config = agent_config(task.mppi, k)
    _, variants, _ = task.planner_models(config.num_variants, config.seed, WarpEngine.varies_meshes)
    return WarpEngine(variants, k, config.horizon, task.substeps, settings), config


def _controls(model: Any, k: int, t: int, sigma: float, seed: int) -> np.ndarray:
    """(K, T, nu) like the agent's samples around a zero plan: N(0, sigma), clipped to the
    ranges of limited actuators."""
    rng = np.random.default_rng(seed)
    limited = model.actuator_ctrllimited.astype(bool)
    low = np.where(limited, model.actuator_ctrlrange[:, 0], -np.inf)
    high = np.where(limited, model.actuator_ctrlrange[:, 1], np.inf)
    return np.clip(rng.normal(0.0, sigma, size=(k, t, model.nu)), low, high).astype(np.float32)


def stage_functions(engine: Any) -> dict[str, Callable[[], None]]:
    """One physics step of ``engine``'s worlds, stage by stage, with its own step function."""
    import mujoco_warp as mjw

    m, d = engine.warp_model, engine.warp_data
    step = engine.step_function
    integrators = {int(mjw.IntegratorType.EULER): mjw.euler,
                   int(mjw.IntegratorType.IMPLICITFAST): mjw.implicit,
                   int(mjw.IntegratorType.IMPLICIT): mjw.implicit}
    stages: dict[str, Callable[[], None]] = {
        "fwd_position": lambda: mjw.fwd_position(m, d, factorize=False),
        "sensor_pos": lambda: mjw.sensor_pos(m, d),
        "fwd_velocity": lambda: mjw.fwd_velocity(m, d),
        "sensor_vel": lambda: mjw.sensor_vel(m, d),
        "fwd_actuation": lambda: mjw.fwd_actuation(m, d),
        "fwd_acceleration": lambda: mjw.fwd_acceleration(m, d, factorize=True),
        "solve": lambda: mjw.solve(m, d),
        "sensor_acc": lambda: mjw.sensor_acc(m, d),
        "step": lambda: step(m, d),
        "reset_data": lambda: mjw.reset_data(m, d),
    }
    if int(m.opt.integrator) in integrators:
        integrate = integrators[int(m.opt.integrator)]
        stages["integrate"] = lambda: integrate(m, d)
    return stages


def profile_stages(engine: Any, repeats: int) -> dict[str, float]:
    """Median microseconds of each stage of one step, each replayed as its own CUDA graph."""
    import warp as wp

    device = engine.device
    out: dict[str, float] = {}
    with wp.ScopedDevice(device):
        for name, fn in stage_functions(engine).items():
            fn()  # build and load every kernel first: a capture cannot compile
            wp.synchronize_device(device)
            with wp.ScopedCapture(device=device) as capture:
                fn()

            def replay(graph: Any = capture.graph) -> None:
                wp.capture_launch(graph)
                wp.synchronize_device(device)

            out[name] = 1e3 * _timed_ms(replay, repeats)
    return out


def profile_kernels(engine: Any) -> dict[str, Any]:
    """GPU time of each kernel of one eager step (CUDA activity timing), by kernel name."""
    import warp as wp

    engine.step()
    engine.synchronize()
    wp.timing_begin(cuda_filter=wp.TIMING_ALL)
    start = time.perf_counter()
    engine.step()
    engine.synchronize()
    wall_us = (time.perf_counter() - start) * 1e6
    results = wp.timing_end()
    by_name: dict[str, list[float]] = collections.defaultdict(list)
    for r in results:
        by_name[r.name].append(r.elapsed * 1e3)  # ms -> us
    rows = sorted(((sum(v), len(v), k) for k, v in by_name.items()), reverse=True)
    return {"eager_wall_us": wall_us, "activities": len(results),
            "gpu_sum_us": sum(r.elapsed for r in results) * 1e3,
            "by_name": [{"name": k, "count": n, "us": round(s, 2)} for s, n, k in rows]}


def profile_engine(task: Any, k: int, settings: WarpSettings, state: Any, repeats: int,
                   sections: bool = False) -> dict[str, Any]:
    """One variant: build time, the rollout and its stages, the graph replay, buffer use; with
    ``sections`` (CUDA only) also :func:`profile_stages` and :func:`profile_kernels`."""
    start = time.perf_counter()
    engine, config = _warp_engine(task, k, settings)
    row: dict[str, Any] = {"settings": dataclasses.asdict(settings),
                           "build_s": round(time.perf_counter() - start, 2),
                           "nconmax": engine.nconmax, "njmax": engine.njmax,
                           "nbody": engine.model.nbody, "cuda_graph": engine.uses_cuda_graph}
    try:
        controls = _controls(engine.model, k, config.horizon, float(np.mean(config.sigma)), 0)
        engine.rollout(state, controls)
        row["rollout_ms"] = _timed_ms(lambda: engine.rollout(state, controls), repeats)
        clock = StageClock()
        engine.stage_timer = clock
        for _ in range(repeats):
            engine.rollout(state, controls)
        engine.stage_timer = None
        row["rollout_stages_ms"] = clock.medians_ms()

        def replay() -> None:
            engine.launch()
            engine.synchronize()

        row["graph_replay_ms"] = _timed_ms(replay, repeats)
        row["per_physics_step_us"] = (1e3 * row["graph_replay_ms"]
                                      / (config.horizon * task.substeps))
        row["usage"] = dataclasses.asdict(engine.check_overflow())
        if sections and engine.uses_cuda_graph:
            row["stages_us"] = profile_stages(engine, repeats)
            try:
                row["kernels"] = profile_kernels(engine)
            except Exception as err:  # CUDA activity timing needs CUPTI
                row["kernels"] = {"error": repr(err)}
    finally:
        engine.close()
    return row


def profile_agent(env_id: str, task: Any, k: int, settings: WarpSettings, repeats: int,
                  seed: int, warm_steps: int = 5) -> dict[str, float]:
    """Median ms of ``MPPIAgent.act`` and of its stages, the rollout's own stages inside it."""
    import gymnasium as gym

    from mppi_gym.envs.builder import build_planner

    agent = build_planner(task, engine="warp", engine_settings=settings,
                          config=agent_config(task.mppi, k))
    env = gym.make(env_id)
    try:
        obs, _ = env.reset(seed=seed)
        for _ in range(warm_steps):
            obs, *_ = env.step(agent.act(obs))
        act_times = []
        clock = StageClock()
        agent.stage_timer = clock
        agent.engine.stage_timer = clock  # type: ignore[attr-defined]
        for _ in range(repeats):
            start = time.perf_counter()
            action = agent.act(obs)
            act_times.append(time.perf_counter() - start)
            obs, *_ = env.step(action)
        return {"act": _median_ms(act_times), **clock.medians_ms()}
    finally:
        agent.close()
        env.close()


def start_state(env_id: str, seed: int, steps: int, settings: WarpSettings) -> Any:
    """The world's state after ``steps`` MPPI steps (task defaults, warp engine) from reset."""
    import gymnasium as gym

    from mppi_gym.engines import State
    from mppi_gym.envs.builder import build_planner

    env = gym.make(env_id)
    task = env.unwrapped.task  # type: ignore[attr-defined]
    obs, _ = env.reset(seed=seed)
    if steps > 0:
        agent = build_planner(task, engine="warp", engine_settings=settings)
        for _ in range(steps):
            obs, *_ = env.step(agent.act(obs))
        agent.close()
    parts = task.split_obs(obs)
    env.close()
    return State(qpos=np.asarray(parts.qpos), qvel=np.asarray(parts.qvel))


# --------------------------------------------------------------------------- the command


def _variant(text: str) -> tuple[str, list[str]]:
    """``name:key=value,key=value`` -> (name, ["key=value", ...]), checked against
    WarpSettings now."""
    name, sep, body = text.partition(":")
    if not name or not sep or not body:
        raise argparse.ArgumentTypeError(f"expected NAME:KEY=VALUE[,KEY=VALUE], got {text!r}")
    items = [item for item in body.split(",") if item]
    try:
        replace_from_strings(WarpSettings(), items)
    except (TypeError, ValueError) as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return name, items


def add_profile_command(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``profile`` to the CLI's subparsers; the CLI adds ``--samples`` (alias ``--k``),
    ``--seed`` and ``--engine-option`` (WarpSettings fields over the task's, for every variant)
    from the shared options (:mod:`mppi_gym.cli_args`)."""
    p = subparsers.add_parser(
        "profile", help="where the time of a task's warp rollout and MPPI iteration goes",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="mppi_gym/PandaPush-v0", help="registered task id")
    p.add_argument("--repeats", type=int, default=50)
    p.add_argument("--warm-steps", type=int, default=40,
                   help="MPPI steps before the profiled state (40: PandaPush's stick at the block)")
    p.add_argument("--variant", action="append", default=[], type=_variant,
                   metavar="NAME:KEY=VALUE,...",
                   help="also profile the engine with these WarpSettings fields, e.g. "
                        "allsensors:skip_unrecorded_sensors=0")
    p.add_argument("--no-sections", dest="sections", action="store_false",
                   help="skip the stage graphs and the kernel timing of the base variant")
    p.add_argument("--agent", action="store_true", help="also time MPPIAgent.act by stage")
    p.add_argument("--json", required=True, type=output_path, metavar="PATH",
                   help="where to write the results (checked first)")
    p.set_defaults(func=cmd_profile)
    return p


def cmd_profile(args: argparse.Namespace) -> int:
    import mppi_gym
    from mppi_gym.engines import engine_class

    if args.samples < 1 or args.repeats < 1:
        raise SystemExit(f"error: --samples and --repeats must be >= 1, got {args.samples}, "
                         f"{args.repeats}")
    try:
        engine_class("warp")  # ImportError without the gpu extra: say so before any work
        task = mppi_gym.make_task(args.env)
        base = replace_from_strings(task.planner.warp, args.engine_option)
    except (TypeError, ValueError, ImportError) as err:
        raise SystemExit(f"error: {err}") from None
    doc: dict[str, Any] = {"date": now_utc(), "command": shlex.join(["mppi-gym", *args.argv]),
                           "machine": machine_info(), "env": args.env, "k": args.samples,
                           "variants": {}}
    state = start_state(args.env, args.seed, args.warm_steps, base)
    doc["state_qpos"] = np.asarray(state.qpos).tolist()
    variants = [("base", base)] + [(name, replace_from_strings(base, items))
                                   for name, items in args.variant]
    for i, (name, settings) in enumerate(variants):
        try:
            row = profile_engine(task, args.samples, settings, state, args.repeats,
                                 sections=args.sections and i == 0)
        except Exception as err:  # one bad variant must not lose the others
            row = {"settings": dataclasses.asdict(settings), "error": repr(err)}
        doc["variants"][name] = row
        if "error" in row:
            print(f"{name:>12}: {row['error']}", flush=True)
        else:
            print(f"{name:>12}: rollout {row['rollout_ms']:.2f} ms, replay "
                  f"{row['graph_replay_ms']:.2f} ms, solver iterations "
                  f"{row['usage']['solver_iterations_mean']:.2f} mean "
                  f"{row['usage']['solver_iterations_max']} max", flush=True)
        write_json(args.json, doc)
    if args.agent:
        doc["agent_ms"] = {}
        for name, settings in variants:
            try:
                doc["agent_ms"][name] = profile_agent(args.env, task, args.samples, settings,
                                                      args.repeats, args.seed)
            except Exception as err:
                doc["agent_ms"][name] = {"error": repr(err)}
            print(f"agent {name} [ms]:", {k: round(v, 3) if isinstance(v, float) else v
                                          for k, v in doc["agent_ms"][name].items()},
                  flush=True)
            write_json(args.json, doc)
    print(f"wrote {args.json}", file=sys.stderr)
    return 0
