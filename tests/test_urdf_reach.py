"""A robot from a URDF is an asset plus a cost: MPPI reaching with example-robot-data's Panda.

Nothing in agents/ or engines/ knows this robot; the task below is the whole integration.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mppi_gym.agents import MPPIAgent, MPPIConfig
from mppi_gym.robots import PANDA_HOME, attach_robot, find_package, load_urdf
from mppi_gym.tasks import Task


def panda_urdf():
    try:
        root = find_package("example-robot-data")
    except FileNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install -e '.[urdf]')")
    return root / "robots" / "panda_description" / "urdf" / "panda.urdf"


@dataclasses.dataclass(frozen=True)
class ReachWeights:
    goal: float = 1.0


class UrdfPandaReach(Task):
    """Reach a point with the flange of a Panda loaded from its URDF."""

    goal_dim = 3
    substeps = 2
    Weights = ReachWeights
    default_mppi = MPPIConfig(num_samples=64, horizon=8, sigma=1.0, knots=3, num_variants=1,
                              eta_min=2.0, eta_max=5.0)

    def spec(self) -> mujoco.MjSpec:
        scene = mujoco.MjSpec()
        scene.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1])
        attach_robot(scene, load_urdf(panda_urdf(), ee_link="panda_link8"), prefix="panda/")
        scene.add_sensor(name="ee_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                         objtype=mujoco.mjtObj.mjOBJ_SITE, objname="panda/ee")
        return scene

    def cost_terms(self, traj, controls, goal):
        return {"goal": self.weights.goal * jnp.linalg.norm(traj.sensor("ee_pos") - goal, axis=-1)}


def test_mppi_reaches_with_a_urdf_robot():
    task = UrdfPandaReach()
    model = task.spec().compile()
    data = mujoco.MjData(model)
    data.qpos[:7] = PANDA_HOME
    mujoco.mj_forward(model, data)
    start = data.sensor("ee_pos").data.copy()
    goal = start + np.array([0.15, 0.2, -0.1])
    agent = MPPIAgent(task, engine="mujoco")
    distances = []
    for _ in range(40):  # 1.6 s of simulated time
        obs = task.make_obs(data.qpos, data.qvel, goal, np.zeros(0))
        data.ctrl[:] = agent.act(obs)
        mujoco.mj_step(model, data, nstep=task.substeps)
        distances.append(float(np.linalg.norm(data.sensor("ee_pos").data - goal)))
    assert distances[0] > 0.2
    assert min(distances) < 0.03, distances
