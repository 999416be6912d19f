#!/usr/bin/env python
"""Time every rollout engine on the same batches and check them against the ``mujoco`` one.

For each scene (the arm-and-box "push" scene built below, plus any ``--model`` file), each engine
(mujoco, mjx, warp) and each K, it builds the engine, times its first call (compilation) and then
the median of ``--repeats`` bare rollouts of K x T control steps; it records memory, and for mjx
and warp it checks every world against the mujoco engine (same state, same controls, variant
k mod V): max error, the share of worlds within tolerance, that worlds with equal controls but
other variants differ and that no two worlds with other controls coincide (a batching bug once
made every world identical), and that a second call with new controls still matches (the CUDA
graph reads the controls buffer, it does not bake them in).

``--agent ENV_ID`` also times a whole MPPI iteration, ``MPPIAgent.act(obs)`` (sampling, rollout,
cost, weights, update), next to the bare rollout of the same agent's engine in the same run.

Everything lands in ``--json`` (written after every measurement, so a crash keeps what was done),
with the card (nvidia-smi), date, command and package versions; a short table is printed last.

Examples::

    python scripts/bench_engines.py --json benchmarks/engines.json
    python scripts/bench_engines.py --engines mujoco,warp --ks 8 --repeats 3 --json /tmp/b.json
    python scripts/bench_engines.py --model scene.xml --agent mppi_gym/PointNav-v0 --json b.json
"""

from __future__ import annotations

import os

# Before JAX starts: JAX must not take 75% of the GPU, which Warp shares, and memory use is part
# of what is measured.
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import argparse
import contextlib
import dataclasses
import datetime
import importlib.metadata
import importlib.util
import json
import platform
import shlex
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.engines import Engine, State, make_engine

# --------------------------------------------------------------------------- scenes

# A 7-DOF arm of capsules on velocity actuators, a stick as its end effector, a free box on a
# table. Elliptic friction cones: with the default pyramidal cone MuJoCo C and MuJoCo Warp pick
# other tangent frames for some contacts (seen for capsule-plane), so their friction pyramids,
# and then their trajectories, differ although both are right; elliptic cones do not depend on
# the frame, which makes the equivalence check sharp. The table top is a plane (box-plane is a
# primitive collider in every engine; box-box is GJK in Warp but a dedicated one in MuJoCo C).
PUSH_XML = """
<mujoco model="capsule_arm_push">
  <compiler angle="radian"/>
  <option timestep="0.02" integrator="implicitfast" cone="{cone}"/>
  <default>
    <joint damping="0.5" armature="0.05"/>
    <geom contype="4" conaffinity="1" friction="0.8 0.02 0.001"/>
    <velocity kv="20" ctrlrange="-1.5 1.5"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1" contype="1" conaffinity="1"/>
    <geom name="table" type="plane" pos="0.45 0 0.4" size="0.45 0.45 0.02" contype="1"
          conaffinity="1"/>
    <geom name="pedestal" type="box" pos="0 0 0.42" size="0.06 0.06 0.02" contype="0"
          conaffinity="0"/>
    <body name="link1" pos="0 0 0.48">
      <joint name="j1" axis="0 0 1" range="-2.9 2.9"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0 0 0.08" size="0.04"/>
      <body name="link2" pos="0 0 0.1">
        <joint name="j2" axis="0 1 0" range="-1.8 1.8"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0 0 0.28" size="0.035"/>
        <body name="link3" pos="0 0 0.3">
          <joint name="j3" axis="0 0 1" range="-2.9 2.9"/>
          <geom name="link3" type="capsule" fromto="0 0 0 0 0 0.08" size="0.03"/>
          <body name="link4" pos="0 0 0.1">
            <joint name="j4" axis="0 1 0" range="-0.1 2.8"/>
            <geom name="link4" type="capsule" fromto="0 0 0 0 0 0.22" size="0.03"/>
            <body name="link5" pos="0 0 0.24">
              <joint name="j5" axis="0 0 1" range="-2.9 2.9"/>
              <geom name="link5" type="capsule" fromto="0 0 0 0 0 0.06" size="0.025"/>
              <body name="link6" pos="0 0 0.08">
                <joint name="j6" axis="0 1 0" range="-2 2"/>
                <geom name="link6" type="capsule" fromto="0 0 0 0 0 0.05" size="0.025"/>
                <body name="link7" pos="0 0 0.07">
                  <joint name="j7" axis="0 0 1" range="-2.9 2.9"/>
                  <geom name="stick" type="capsule" fromto="0 0 0 0 0 0.14" size="0.012"
                        contype="1" conaffinity="1"/>
                  <site name="tip" pos="0 0 0.152"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="box" pos="0.55 0 0.43">
      <freejoint/>
      <geom name="box" type="box" size="0.03 0.03 0.03" mass="0.3" contype="1" conaffinity="1"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="v1" joint="j1"/>
    <velocity name="v2" joint="j2"/>
    <velocity name="v3" joint="j3"/>
    <velocity name="v4" joint="j4"/>
    <velocity name="v5" joint="j5"/>
    <velocity name="v6" joint="j6"/>
    <velocity name="v7" joint="j7"/>
  </actuator>
  <sensor>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
    <framepos name="box_pos" objtype="body" objname="box"/>
    <framequat name="box_quat" objtype="body" objname="box"/>
    <contact name="stick_box" geom1="stick" geom2="box" data="found force" reduce="maxforce"
             num="1"/>
  </sensor>
  <keyframe>
    <!-- stick upright 3 cm behind the box, the box resting on the table -->
    <key name="start" qpos="0 0.7589 0 1.6068 0 0.818 0  0.55 0 0.43 1 0 0 0"/>
  </keyframe>
</mujoco>
"""
PUSH_TIMESTEP, PUSH_SUBSTEPS, PUSH_HORIZON = 0.02, 2, 8


@dataclasses.dataclass
class Scene:
    """Models to roll out: V variants (rollout k uses k mod V), a start state, step counts."""

    name: str
    variants: list[mujoco.MjModel]
    state: State
    horizon: int
    substeps: int
    source: str


def push_scene(num_variants: int, seed: int, cone: str) -> Scene:
    """The arm-and-box scene; variants scale link2's and the box's mass and the box friction."""
    rng = np.random.default_rng(seed)
    variants = []
    for v in range(num_variants):
        spec = mujoco.MjSpec.from_string(PUSH_XML.format(cone=cone))
        if v > 0:  # variant 0 is the nominal model
            spec.geom("link2").density = 1000.0 * rng.uniform(0.7, 1.3)
            spec.geom("box").mass = 0.3 * rng.uniform(0.7, 1.3)
            spec.geom("box").friction = [0.8 * rng.uniform(0.7, 1.3), 0.02, 0.001]
        variants.append(spec.compile())
    m = variants[0]
    assert m.opt.timestep == PUSH_TIMESTEP
    return Scene(f"push[{cone}]", variants, State(m.key_qpos[0].copy(), np.zeros(m.nv)),
                 PUSH_HORIZON, PUSH_SUBSTEPS, "scripts/bench_engines.py:PUSH_XML")


def file_scene(path: str, horizon: int, substeps: int) -> Scene:
    """A model file as one variant, starting from its first keyframe (else qpos0) at rest."""
    try:
        model = mujoco.MjModel.from_xml_path(path)
    except ValueError as err:
        raise SystemExit(f"--model {path!r} does not compile: {err}") from err
    qpos = model.key_qpos[0].copy() if model.nkey else model.qpos0.copy()
    return Scene(Path(path).stem, [model], State(qpos, np.zeros(model.nv)), horizon, substeps,
                 str(path))


def random_controls(model: mujoco.MjModel, k: int, t: int, seed: int) -> np.ndarray:
    """(K, T, nu) uniform in each actuator's ctrlrange ([-1, 1] where unlimited)."""
    rng = np.random.default_rng(seed)
    limited = model.actuator_ctrllimited.astype(bool)
    low = np.where(limited, model.actuator_ctrlrange[:, 0], -1.0)
    high = np.where(limited, model.actuator_ctrlrange[:, 1], 1.0)
    return rng.uniform(low, high, size=(k, t, model.nu))


def paired_controls(model: mujoco.MjModel, k: int, t: int, seed: int) -> np.ndarray:
    """(K, T, nu) where rollouts 2j and 2j+1 share one random sequence (K even)."""
    half = random_controls(model, (k + 1) // 2, t, seed)
    return np.repeat(half, 2, axis=0)[:k]


# --------------------------------------------------------------------------- engines


def available_engines() -> list[str]:
    """mujoco always; mjx and warp where installed. On a CPU only mujoco is worth timing."""
    names = ["mujoco"]
    if importlib.util.find_spec("mujoco.mjx") is not None:
        names.append("mjx")
    if importlib.util.find_spec("warp") and importlib.util.find_spec("mujoco_warp"):
        names.append("warp")
    return names


def gpu_present() -> bool:
    return any(d.platform == "gpu" for d in jax.devices())


def engine_controls(name: str, controls: np.ndarray) -> Any:
    """Controls as the engine meets them inside MPPI: a device array for GPU engines."""
    if base_engine(name) == "mujoco":
        return controls
    return jax.device_put(jnp.asarray(controls, dtype=jnp.float32))


def block(traj: Any) -> None:
    jax.block_until_ready((traj.qpos, traj.qvel, traj.sensordata))


def base_engine(name: str) -> str:
    """``warp[16:64]`` (warp with nconmax=16, njmax=64) -> ``warp``."""
    return name.split("[", 1)[0]


def build_engine(name: str, scene: Scene, k: int, options: dict[str, Any]) -> Engine:
    return make_engine(base_engine(name), scene.variants, k, scene.horizon, scene.substeps,
                       **options)


def engine_options(name: str, args: argparse.Namespace) -> dict[str, Any]:
    base = base_engine(name)
    if base == "mujoco":
        return {"nthread": args.nthread} if args.nthread else {}
    out: dict[str, Any] = {}
    if base == "warp":
        if args.warp_device:
            out["device"] = args.warp_device
        out.update(args.warp_option)
        if "[" in name:
            ncon, nj = name[len("warp["):-1].split(":")
            out.update(nconmax=int(ncon), njmax=int(nj))
    return out


WARP_FLAGS = ("fused_tree", "graph_conditional")
WARP_COUNTS = ("nconmax", "njmax", "iterations", "ls_iterations")


def warp_option(text: str) -> tuple[str, Any]:
    """``fused_tree=1`` -> ("fused_tree", True); ``iterations=5`` -> ("iterations", 5)."""
    key, _, value = text.partition("=")
    if key in WARP_FLAGS and value in ("0", "1"):
        return key, value == "1"
    if key in WARP_COUNTS and value.isdigit():
        return key, int(value)
    raise argparse.ArgumentTypeError(
        f"{text!r}: expected one of {', '.join(f + '=0|1' for f in WARP_FLAGS)} "
        f"or {', '.join(f + '=N' for f in WARP_COUNTS)}")


# --------------------------------------------------------------------------- measurement


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def jax_bytes() -> dict[str, int]:
    stats = jax.devices()[0].memory_stats() or {}
    return {k: int(v) for k, v in stats.items() if k in ("bytes_in_use", "peak_bytes_in_use")}


def warp_bytes() -> int | None:
    if importlib.util.find_spec("warp") is None:
        return None
    import warp as wp

    wp.init()
    if wp.get_cuda_device_count() == 0:
        return None
    dev = wp.get_device("cuda:0")
    if wp.is_mempool_enabled(dev):
        return int(wp.get_mempool_used_mem_current(dev))
    return int(dev.total_memory - dev.free_memory)


@contextlib.contextmanager
def memory_probe(row: dict[str, Any]) -> Iterator[None]:
    """Record host RSS and device bytes added while the block runs into ``row['memory']``."""
    rss0, jax0, warp0 = rss_bytes(), jax_bytes(), warp_bytes()
    yield
    mem: dict[str, Any] = {"host_rss_delta_bytes": rss_bytes() - rss0}
    jax1 = jax_bytes()
    if "bytes_in_use" in jax1:
        mem["jax_device_delta_bytes"] = jax1["bytes_in_use"] - jax0.get("bytes_in_use", 0)
        mem["jax_device_peak_bytes"] = jax1.get("peak_bytes_in_use")
    warp1 = warp_bytes()
    if warp1 is not None and warp0 is not None:
        mem["warp_device_delta_bytes"] = warp1 - warp0
    row["memory"] = mem


def timed(fn: Callable[[], Any], repeats: int) -> dict[str, Any]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - start))
    arr = np.asarray(times)
    return {"median_ms": float(np.median(arr)), "p10_ms": float(np.percentile(arr, 10)),
            "p90_ms": float(np.percentile(arr, 90)), "min_ms": float(arr.min()),
            "repeats": repeats}


TOLERANCE = {"qpos": 1e-3, "qvel": 1e-2, "sensordata": 1e-2}  # float32 vs float64, 16 steps


def compare(traj: Any, ref: Any) -> dict[str, Any]:
    """Per-field max error and the share of worlds within :data:`TOLERANCE` in every field."""
    out: dict[str, Any] = {}
    ok = None
    for field, tol in TOLERANCE.items():
        a = np.asarray(getattr(traj, field), dtype=np.float64)
        b = np.asarray(getattr(ref, field), dtype=np.float64)
        if field == "sensordata":  # forces scale with the scene: compare relative to the largest
            tol = tol * max(1.0, float(np.abs(b).max()))
        per_world = np.abs(a - b).reshape(len(a), -1).max(axis=1) if a.size else np.zeros(len(a))
        out[f"{field}_max_err"] = float(per_world.max())
        out[f"{field}_median_world_err"] = float(np.median(per_world))
        within = per_world <= tol
        ok = within if ok is None else ok & within
    out["worlds_within_tol"] = float(np.mean(ok)) if ok is not None else 1.0
    out["tolerance"] = dict(TOLERANCE, sensordata_relative_to_max=True)
    return out


def check_engine(engine: Engine, reference: Engine, scene: Scene, k: int, seed: int,
                 name: str) -> dict[str, Any]:
    """Trajectory equivalence, per-world controls and variants, and a second call."""
    m = scene.variants[0]
    v = len(scene.variants)
    out: dict[str, Any] = {}
    controls = paired_controls(m, k, scene.horizon, seed)
    traj = engine.rollout(scene.state, engine_controls(name, controls))
    block(traj)
    # A copy: the warp engine's outputs are views that its next rollout overwrites.
    qpos = np.array(traj.qpos)
    out["first"] = compare(traj, reference.rollout(scene.state, controls))
    final = np.round(qpos[:, -1], 6)
    out["distinct_final_qpos"] = int(np.unique(final[::2], axis=0).shape[0])
    out["expected_distinct"] = len(final[::2])
    if v > 1 and k > 1:
        # Rollouts 2j and 2j+1 share controls; with V even they have other variants.
        gaps = np.abs(qpos[0::2][: k // 2] - qpos[1::2][: k // 2]).reshape(k // 2, -1).max(1)
        out["variant_pairs_min_gap"] = float(gaps.min())
        out["variant_pairs_identical"] = int(np.sum(gaps == 0.0))
    again = random_controls(m, k, scene.horizon, seed + 1)
    traj2 = engine.rollout(scene.state, engine_controls(name, again))
    block(traj2)
    out["second"] = compare(traj2, reference.rollout(scene.state, again))
    out["second_differs_from_first"] = bool(np.abs(np.asarray(traj2.qpos) - qpos).max() > 1e-6)
    out["passed"] = bool(
        out["first"]["worlds_within_tol"] >= 0.95
        and out["second"]["worlds_within_tol"] >= 0.95
        and out["distinct_final_qpos"] == out["expected_distinct"]
        and out.get("variant_pairs_identical", 0) == 0
        and out["second_differs_from_first"]
    )
    return out


# --------------------------------------------------------------------------- runs


class Report:
    """The JSON document, rewritten after every row."""

    def __init__(self, path: Path, meta: dict[str, Any]) -> None:
        self.path = path
        self.doc: dict[str, Any] = {"meta": meta, "rollout": [], "agent": []}
        self.write()

    def add(self, section: str, row: dict[str, Any]) -> None:
        self.doc[section].append(row)
        self.write()

    def write(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.doc, indent=1, default=_jsonable))
        tmp.replace(self.path)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return dataclasses.asdict(x)
    return str(x)


def bench_rollouts(scene: Scene, engines: Sequence[str], args: argparse.Namespace,
                   report: Report) -> None:
    m = scene.variants[0]
    for k in args.ks:
        controls = random_controls(m, k, scene.horizon, args.seed)
        reference: Engine | None = None
        try:
            if args.check and any(e != "mujoco" for e in engines):
                reference = build_engine("mujoco", scene, k, engine_options("mujoco", args))
            for name in engines:
                row = bench_one(scene, name, k, controls, reference, args)
                report.add("rollout", row)
                print(_row_line(row), flush=True)
        finally:
            if reference is not None:
                reference.close()


def bench_one(scene: Scene, name: str, k: int, controls: np.ndarray,
              reference: Engine | None, args: argparse.Namespace) -> dict[str, Any]:
    row: dict[str, Any] = {"scene": scene.name, "engine": name, "K": k, "T": scene.horizon,
                           "substeps": scene.substeps, "V": len(scene.variants),
                           "dt": float(scene.variants[0].opt.timestep)}
    engine = None
    try:
        with memory_probe(row):
            start = time.perf_counter()
            engine = build_engine(name, scene, k, engine_options(name, args))
            row["build_s"] = time.perf_counter() - start
            u = engine_controls(name, controls)
            start = time.perf_counter()
            block(engine.rollout(scene.state, u))
            row["first_call_s"] = time.perf_counter() - start
            for _ in range(args.warmup):
                block(engine.rollout(scene.state, u))
        row.update(timed(lambda: block(engine.rollout(scene.state, u)), args.repeats))
        row["ms_per_physics_step"] = row["median_ms"] / (scene.horizon * scene.substeps)
        if base_engine(name) == "warp":
            row["warp"] = warp_info(engine, scene, u)
        if reference is not None and name != "mujoco":
            row["check"] = check_engine(engine, reference, scene, k, args.seed + 100, name)
    except Exception as err:  # one failing engine must not cost the other measurements
        row["error"] = f"{type(err).__name__}: {err}"
        row["traceback"] = traceback.format_exc(limit=6)
    finally:
        if engine is not None:
            engine.close()
    return row


def warp_info(engine: Any, scene: Scene, controls: Any) -> dict[str, Any]:
    """Buffer sizes and use, and whether the graph and the zero-copy hand-off are in effect."""
    traj = engine.rollout(scene.state, controls)
    return {"device": str(engine.device), "nconmax": engine.nconmax, "njmax": engine.njmax,
            "naconmax": engine.naconmax, "cuda_graph": engine.uses_cuda_graph,
            "zero_copy_to_jax": bool(traj.qpos.unsafe_buffer_pointer()
                                     == engine._qpos_out.ptr),
            "usage": dataclasses.asdict(engine.usage)}


def bench_agents(env_ids: Sequence[str], engines: Sequence[str], args: argparse.Namespace,
                 report: Report) -> None:
    """Full MPPI iterations (``agent.act``) and the same agent's bare rollout, same run."""
    try:
        from mppi_gym.agents.mppi import MPPIAgent
        from mppi_gym.envs import task_for_id
    except ImportError as err:
        report.add("agent", {"error": f"agent mode unavailable: {err}"})
        print(f"agent mode skipped: {err}")
        return
    import gymnasium as gym

    import mppi_gym  # noqa: F401  (registers the env ids)

    for env_id in env_ids:
        for k in args.ks:
            for name in engines:
                row: dict[str, Any] = {"env_id": env_id, "engine": name, "K": k}
                agent = None
                env = None
                try:
                    task = task_for_id(env_id)
                    cfg = task.mppi
                    cfg = dataclasses.replace(
                        cfg, num_samples=k, horizon=args.agent_horizon or cfg.horizon,
                        num_variants=min(cfg.num_variants, k),
                        eta_max=min(cfg.eta_max, float(k)),
                        eta_min=min(cfg.eta_min, float(k) / 2),
                    )
                    row.update(T=cfg.horizon, substeps=task.substeps, V=cfg.num_variants)
                    with memory_probe(row):
                        start = time.perf_counter()
                        agent = MPPIAgent(task, config=cfg, engine=base_engine(name),
                                          **engine_options(name, args))
                        row["build_s"] = time.perf_counter() - start
                        env = gym.make(env_id)
                        obs, _ = env.reset(seed=args.seed)
                        start = time.perf_counter()
                        agent.act(obs)
                        row["first_act_s"] = time.perf_counter() - start
                        for _ in range(args.warmup):
                            agent.act(obs)
                    # act() returns a host action, so each call is complete when it returns;
                    # the world step between calls is not timed.
                    act_times: list[float] = []
                    for _ in range(args.repeats):
                        start = time.perf_counter()
                        action = agent.act(obs)
                        act_times.append(1e3 * (time.perf_counter() - start))
                        obs, _, term, trunc, _ = env.step(action)
                        if term or trunc:
                            obs, _ = env.reset(seed=args.seed)
                    parts = task.split_obs(obs)
                    state = State(parts.qpos, parts.qvel)
                    if agent.last is None:
                        raise RuntimeError("MPPIAgent.act left no diagnostics (agent.last)")
                    controls = engine_controls(name, np.asarray(agent.last.controls))
                    engine = agent.engine

                    def bare_rollout(engine=engine, state=state, controls=controls) -> None:
                        block(engine.rollout(state, controls))

                    rollout = timed(bare_rollout, args.repeats)
                    act = np.asarray(act_times)
                    row["act_median_ms"] = float(np.median(act))
                    row["act_p90_ms"] = float(np.percentile(act, 90))
                    row["rollout_median_ms"] = rollout["median_ms"]
                    row["act_over_rollout"] = row["act_median_ms"] / rollout["median_ms"]
                    row["act_hz"] = 1e3 / row["act_median_ms"]
                except Exception as err:
                    row["error"] = f"{type(err).__name__}: {err}"
                    row["traceback"] = traceback.format_exc(limit=6)
                finally:
                    if agent is not None:
                        agent.close()
                    if env is not None:
                        env.close()
                report.add("agent", row)
                print(_agent_line(row), flush=True)


# --------------------------------------------------------------------------- metadata, output


def card_name() -> str:
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version,memory.total",
                              "--format=csv,noheader"], capture_output=True, text=True,
                             timeout=20, check=True).stdout.strip()
        return out or "no GPU (nvidia-smi printed nothing)"
    except (OSError, subprocess.SubprocessError):
        return "no GPU (nvidia-smi unavailable)"


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("mujoco", "mujoco-mjx", "warp-lang", "mujoco-warp", "jax", "jaxlib", "numpy",
                 "gymnasium"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _row_line(row: dict[str, Any]) -> str:
    head = f"{row['scene']:<16} {row['engine']:<7} K={row['K']:<5}"
    if "error" in row:
        return f"{head} ERROR {row['error'][:160]}"
    check = row.get("check")
    verdict = "" if check is None else (
        f"  check {'ok' if check['passed'] else 'FAILED'} "
        f"(qpos err max {check['first']['qpos_max_err']:.1e}, "
        f"{100 * check['first']['worlds_within_tol']:.0f}% worlds in tol)")
    return (f"{head} median {row['median_ms']:8.2f} ms  ({row['ms_per_physics_step']:.3f} "
            f"ms/step)  first call {row['first_call_s']:.1f} s{verdict}")


def _agent_line(row: dict[str, Any]) -> str:
    head = f"agent {row['env_id']:<24} {row['engine']:<7} K={row['K']:<5}"
    if "error" in row:
        return f"{head} ERROR {row['error'][:160]}"
    return (f"{head} act {row['act_median_ms']:8.2f} ms ({row['act_hz']:.0f} Hz)  rollout "
            f"{row['rollout_median_ms']:8.2f} ms  ratio {row['act_over_rollout']:.2f}")


def summary(doc: dict[str, Any]) -> str:
    lines = ["", "median ms per batch (bare rollout):"]
    rows = [r for r in doc["rollout"] if "error" not in r]
    scenes = sorted({r["scene"] for r in rows})
    engines = list(dict.fromkeys(r["engine"] for r in rows))
    for scene in scenes:
        lines.append(f"  {scene}: " + " | ".join(["K", *engines]))
        for k in sorted({r["K"] for r in rows if r["scene"] == scene}):
            cells = []
            for e in engines:
                match = [r for r in rows if r["scene"] == scene and r["K"] == k
                         and r["engine"] == e]
                cells.append(f"{match[0]['median_ms']:.2f}" if match else "-")
            lines.append(f"    {k} | " + " | ".join(cells))
    for r in doc["rollout"]:
        if "error" in r:
            lines.append(f"  error: {r['scene']} {r['engine']} K={r['K']}: {r['error'][:200]}")
    return "\n".join(lines)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", required=True, type=Path, help="where to write the results")
    p.add_argument("--engines", default=None,
                   help="comma list of mujoco,mjx,warp (default: mujoco, plus mjx and warp "
                        "when a GPU is present)")
    p.add_argument("--ks", default="256,1024,4096", help="comma list of K (default 256,1024,4096)")
    p.add_argument("--model", action="append", default=[], help="also bench this MJCF file")
    p.add_argument("--horizon", type=int, default=PUSH_HORIZON,
                   help="T for --model files (the push scene uses T=8)")
    p.add_argument("--substeps", type=int, default=PUSH_SUBSTEPS,
                   help="substeps for --model files (the push scene uses 2)")
    p.add_argument("--variants", type=int, default=4, help="V variants of the push scene")
    p.add_argument("--cone", choices=("elliptic", "pyramidal"), default="elliptic",
                   help="friction cone of the push scene")
    p.add_argument("--no-push", action="store_true", help="skip the built-in push scene")
    p.add_argument("--repeats", type=int, default=20, help="timed calls per row")
    p.add_argument("--warmup", type=int, default=3, help="untimed calls after the first")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--nthread", type=int, default=None, help="mujoco threads (default: all)")
    p.add_argument("--warp-device", default=None, help="Warp device, e.g. cpu (default: CUDA)")
    p.add_argument("--warp-sizes", action="append", default=[], metavar="NCON:NJ",
                   help="also time warp with nconmax=NCON, njmax=NJ per world (vs the default "
                        "sizes, which hold every contact the model can make)")
    p.add_argument("--warp-option", action="append", default=[], type=warp_option,
                   metavar="KEY=VALUE", help="a WarpEngine argument for every warp row, "
                   "over the task's (e.g. fused_tree=1, iterations=5)")
    p.add_argument("--no-check", dest="check", action="store_false",
                   help="skip the equivalence checks against the mujoco engine")
    p.add_argument("--agent", action="append", default=[], metavar="ENV_ID",
                   help="also time MPPIAgent.act on this registered task")
    p.add_argument("--agent-horizon", type=int, default=None,
                   help="T for --agent (default: the task's)")
    args = p.parse_args(argv)
    try:
        args.ks = [int(k) for k in args.ks.split(",")]
    except ValueError:
        p.error(f"--ks must be comma-separated integers, got {args.ks!r}")
    if any(k < 1 for k in args.ks):
        p.error(f"every K must be >= 1, got {args.ks}")
    if args.repeats < 1 or args.warmup < 0:
        p.error("--repeats must be >= 1 and --warmup >= 0")
    known = available_engines()
    if args.engines is None:
        args.engines = known if gpu_present() else ["mujoco"]
    else:
        args.engines = [e.strip() for e in args.engines.split(",") if e.strip()]
        missing = [e for e in args.engines if e not in known]
        if missing:
            p.error(f"engines {missing} are not installed here (available: {known}); for warp: "
                    "pip install 'mppi_gym[gpu]'")
    for sizes in args.warp_sizes:
        try:
            ncon, nj = (int(x) for x in sizes.split(":"))
        except ValueError:
            p.error(f"--warp-sizes takes NCON:NJ, e.g. 16:64, got {sizes!r}")
        if "warp" not in args.engines:
            p.error("--warp-sizes needs the warp engine")
        args.engines.append(f"warp[{ncon}:{nj}]")
    return args


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    meta = {
        "card": card_name(),
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": shlex.join([Path(sys.executable).name, *sys.argv]),
        "versions": versions(),
        "jax_devices": [str(d) for d in jax.devices()],
        "engines": args.engines,
        "note": "times are wall-clock ms per call of engine.rollout (K x T control steps, "
                "results on the device and complete); first_call_s includes compilation",
    }
    report = Report(args.json, meta)
    print(f"card: {meta['card']}; engines: {', '.join(args.engines)}; K: {args.ks}", flush=True)
    scenes = [] if args.no_push else [push_scene(args.variants, args.seed, args.cone)]
    scenes += [file_scene(path, args.horizon, args.substeps) for path in args.model]
    for scene in scenes:
        bench_rollouts(scene, args.engines, args, report)
    if args.agent:
        bench_agents(args.agent, args.engines, args, report)
    print(summary(report.doc))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
