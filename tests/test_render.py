"""Offscreen rendering of every task, in a child process with MuJoCo's software GL (OSMesa).

MUJOCO_GL must be set before MuJoCo creates a context, so the render runs in a fresh Python
process. CI installs Debian's libosmesa6; without it the test is skipped, saying so.
"""

from __future__ import annotations

import ctypes.util
import json
import os
import subprocess
import sys

import pytest

from mppi_gym.envs import TASKS

CHILD = r"""
import json, sys
import gymnasium as gym
import numpy as np
import mppi_gym

env_id, kwargs = sys.argv[1], json.loads(sys.argv[2])
env = gym.make(env_id, render_mode="rgb_array", width=96, height=64, **kwargs)
frames = []
for seed in (0, 1):  # the second reset swaps in a newly drawn world where randomized
    env.reset(seed=seed)
    env.step(env.action_space.sample() * 0)
    frames.append(env.render())
env.close()
a, b = frames
print(json.dumps({"shape": list(a.shape), "dtype": str(a.dtype), "std": float(a.std()),
                  "differ": bool(np.any(a != b))}))
"""


@pytest.mark.parametrize("env_id", [s.id for s in TASKS])
def test_render_rgb_array(env_id):
    if ctypes.util.find_library("OSMesa") is None:
        pytest.skip("libOSMesa is not installed (apt-get install libosmesa6)")
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    out = subprocess.run([sys.executable, "-c", CHILD, env_id, "{}"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    frame = json.loads(out.stdout.strip().splitlines()[-1])
    assert frame["shape"] == [64, 96, 3] and frame["dtype"] == "uint8"
    assert frame["std"] > 1.0  # a scene, not a blank image
    assert frame["differ"]  # episodes with other seeds look different
