"""Engines estimate their buffer memory before allocating and refuse sizes that cannot fit."""

from __future__ import annotations

import importlib.util

import mujoco
import numpy as np
import pytest
from conftest import PUSHER_XML

from mppi_gym.engines import State, make_engine
from mppi_gym.settings import MjxSettings, MujocoSettings, WarpSettings

ENGINES = [("mujoco", MujocoSettings(nthread=1)), ("mjx", MjxSettings())]
if importlib.util.find_spec("mujoco_warp") is not None:
    ENGINES.append(("warp", WarpSettings(device="cpu")))
IDS = [name for name, _ in ENGINES]


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(PUSHER_XML)


@pytest.mark.parametrize(("name", "settings"), ENGINES, ids=IDS)
def test_a_size_that_cannot_fit_is_refused_with_the_estimate(name, settings, model):
    with pytest.raises(ValueError, match=r"needs at least [\d.]+ GiB for num_samples=100000000 "
                                         r"rollouts of horizon=64 steps .* GiB is free"):
        make_engine(name, [model], 10**8, 64, 1, settings)


@pytest.mark.parametrize(("name", "settings"), ENGINES, ids=IDS)
def test_the_estimate_covers_the_recorded_rollouts_and_grows_with_k(name, settings, model):
    small = make_engine(name, [model], 8, 4, 1, settings)
    large = make_engine(name, [model], 16, 4, 1, settings)
    try:
        traj = small.rollout(State(np.zeros(model.nq), np.zeros(model.nv)),
                             np.zeros((8, 4, model.nu)))
        recorded = sum(np.asarray(a).nbytes for a in (traj.qpos, traj.qvel, traj.sensordata))
        assert small.memory_estimate() >= recorded
        assert large.memory_estimate() > small.memory_estimate()
    finally:
        small.close()
        large.close()


def test_an_address_space_limit_bounds_the_check():
    # Under `ulimit -v` the machine's free memory is not what an allocation can get: a K the
    # limit cannot hold must be refused by the check, not fail (or abort) while allocating.
    # A fresh interpreter, as the limit cannot be lifted again.
    import subprocess
    import sys

    code = f"""
import resource
import mujoco
from mppi_gym.engines import make_engine
from mppi_gym.engines.base import available_host_memory
from mppi_gym.settings import MujocoSettings
vm = next(int(line.split()[1]) * 1024 for line in open("/proc/self/status")
          if line.startswith("VmSize:"))
resource.setrlimit(resource.RLIMIT_AS, (vm + 2**29, resource.RLIM_INFINITY))
left = available_host_memory()
assert 0 < left <= 2**29, left
model = mujoco.MjModel.from_xml_string({PUSHER_XML!r})
try:  # about 1.7 GiB of buffers: over the limit, far under the machine's free memory
    make_engine("mujoco", [model], 100_000, 64, 1, MujocoSettings(nthread=1))
except ValueError as err:
    print(err)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "needs at least 1." in out.stdout and "GiB is free" in out.stdout, out.stdout
