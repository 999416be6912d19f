"""Probe of the MuJoCo 4.2 move: MPPIAgent.act median and p99 per task, one code path for the
3.17 tree (cd2dc89) and the 4.2 tree, so that both builds are timed alike.

    ENGINE=warp python act_times_engine.py OUT.jsonl K SECONDS mppi_gym/<ID>-v0[:KEY=VALUE,...] ...

K 0 takes each task's default (MobilePickPlace: 256, its CPU row). Each task: 4 warm-up calls,
then at least 30 calls and up to 300 or SECONDS, the world stepping with each action between
calls; one JSON line per task appended to OUT.jsonl.
"""

import json
import os
import sys
import time
import traceback
from importlib import metadata

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import gymnasium as gym
import numpy as np

import mppi_gym
from mppi_gym.agents import MPPIAgent
from mppi_gym.bench.agents import agent_config
from mppi_gym.settings import replace_from_strings

ENGINE = os.environ.get("ENGINE", "warp")


def time_task(env_id: str, options: str, k: int, seconds: float) -> dict:
    task = mppi_gym.make_task(env_id)
    if k <= 0:
        k = 256 if "MobilePick" in env_id else task.mppi.num_samples
    cfg = agent_config(task.mppi, k)
    settings = task.planner.engine(ENGINE)
    if options:
        settings = replace_from_strings(settings, options.split(","))
    began = time.perf_counter()
    agent = MPPIAgent(task, cfg, engine=ENGINE, settings=settings)
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    for _ in range(4):
        agent.act(obs)
    row = {"K": k, "build_s": time.perf_counter() - began}
    times: list[float] = []
    began = time.perf_counter()
    while len(times) < 300 and (len(times) < 30 or time.perf_counter() - began < seconds):
        start = time.perf_counter()
        action = agent.act(obs)
        times.append(1e3 * (time.perf_counter() - start))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset(seed=0)
    agent.close()
    env.close()
    t = np.array(times)
    row.update(T=cfg.horizon, substeps=task.substeps, act_median_ms=float(np.median(t)),
               act_p99_ms=float(np.percentile(t, 99)), n=len(t), hz=float(1e3 / np.median(t)))
    return row


def main() -> None:
    out, k, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    versions = {p: metadata.version(p) for p in ("mujoco", "mujoco-warp", "warp-lang", "jax")}
    for item in sys.argv[4:]:
        env_id, _, options = item.partition(":")
        row = {"env_id": env_id, "options": options, "engine": ENGINE, "versions": versions,
               "code": mppi_gym.__file__}
        try:
            row.update(time_task(env_id, options, k, seconds))
        except Exception as err:  # one task's failure must not cost the others
            row.update(error=repr(err), traceback=traceback.format_exc(limit=5))
        print(json.dumps({key: v for key, v in row.items() if key != "traceback"}), flush=True)
        with open(out, "a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
