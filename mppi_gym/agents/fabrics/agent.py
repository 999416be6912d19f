"""The optimization-fabrics baseline behind the agent interface (``act``, ``reset``).

Fabrics (Ratliff et al. 2021, Spahn et al. 2023; PyPI ``fabrics`` 0.10.0) is the paper's
motion-planning baseline on PointNav and PandaReach. Each ``act`` sends the observed joint
state, the goal and the obstacles of this episode, exactly as the observation carries them, to
the fabrics planner process (``server.py``, in its own environment) and gets the fabric's joint
acceleration ``qddot``. The tasks take joint-velocity commands, so the acceleration is
integrated over one control step from the measured velocity,

    u = clip(qdot + dt * qddot, ctrl_low, ctrl_high),    dt = task.control_dt (0.04 s),

which is fabrics' own velocity mode (``ParameterizedFabricPlanner.concretize(mode="vel")``
builds the same ``qdot + time_step * qddot``), clipped to the actuators' ranges as the world
would clip it.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from mppi_gym.agents.fabrics.client import PlannerProcess
from mppi_gym.agents.fabrics.problems import FabricsProblem, problem_for
from mppi_gym.tasks.base import Task

__all__ = ["FabricsAgent", "FabricsStep", "fabrics_forward_kinematics"]


@dataclasses.dataclass(frozen=True)
class FabricsStep:
    """The last ``act``: the fabric's acceleration (dof,), the command sent (nu,), the
    planner's own solve time and the round trip through the process [s]."""

    qddot: np.ndarray
    action: np.ndarray
    solve_s: float
    roundtrip_s: float


class FabricsAgent:
    """Optimization fabrics on a PointNav or PandaReach task, used like ``MPPIAgent``.

    Args:
        task: the world's task (``env.unwrapped.task``) or one built alone.
        planner: fabrics expressions over the example's (see ``problems.py``), e.g.
            ``{"damper_beta": "5.0"}``.
        python: the fabrics environment's interpreter (default: ``$MPPI_GYM_FABRICS_PYTHON``,
            else the checkout's ``.venv-fabrics``).

    The planner is built once (a few seconds for the Panda) and serves every episode: the
    obstacles and the goal are its parameters. ``solve_times_s`` collects the planner's own
    time of every ``act`` since construction; :meth:`close` stops the process.

    Raises:
        FabricsUnavailable: no fabrics environment (the message says how to make one).
        TypeError: a task other than PointNav or PandaReach.
    """

    def __init__(self, task: Task, planner: Mapping[str, str] | None = None,
                 python: str | os.PathLike[str] | None = None) -> None:
        self.task = task
        self.problem: FabricsProblem = problem_for(task, planner)
        self.dt = float(task.control_dt)
        self._process = PlannerProcess(python)
        try:
            answer = self._process.request(dict(self.problem.build))
        except BaseException:
            self._process.close()
            raise
        self.version = str(answer["version"])
        self.build_s = float(answer["build_s"])
        self.solve_times_s: list[float] = []
        self.last: FabricsStep | None = None

    @property
    def settings(self) -> dict[str, Any]:
        """What a report records: the fabrics version, the example followed, the planner's
        expressions and how an acceleration becomes a command."""
        return {"fabrics": self.version, "environment": self._process.environment,
                "source": self.problem.source,
                "planner": dict(self.problem.build["planner"]),
                "goal_weight": self.problem.build["goal_weight"],
                "command": "u = clip(qdot + dt * qddot, ctrl range), dt = control step",
                "control_dt": self.dt, "build_s": self.build_s}

    def reset(self, seed: int | None = None) -> None:
        """Fabrics is memoryless (a second-order system evaluated at the observed state)."""
        self.last = None

    def act(self, obs: Any) -> np.ndarray:
        """(nu,) joint-velocity command for one observation (obs_dim,).

        Raises:
            ValueError: an observation of the wrong shape or with a NaN or infinite entry.
        """
        obs = np.asarray(obs, dtype=float)
        parts = self.task.split_obs(obs)  # checks the shape
        if not np.isfinite(obs).all():
            bad = np.flatnonzero(~np.isfinite(obs)).tolist()
            raise ValueError(f"observation has non-finite entries at {bad}: {obs.tolist()}")
        start = time.perf_counter()
        answer = self._process.request(self.problem.request(parts))
        roundtrip = time.perf_counter() - start
        qddot = np.asarray(answer["qddot"], dtype=float)
        dof = self.problem.dof
        command = np.zeros(self.task.nu)
        command[:dof] = parts.qvel[:dof] + self.dt * qddot
        action = np.clip(command, self.task.ctrl_low, self.task.ctrl_high)
        solve = float(answer["solve_s"])
        self.solve_times_s.append(solve)
        self.last = FabricsStep(qddot, action, solve, roundtrip)
        return action

    def forward_kinematics(self, q: Any, links: tuple[str, ...] | None = None) -> np.ndarray:
        """(len(links), 3) link origins [m] from the planner's forward kinematics at joints
        ``q`` (dof,) (default links: the problem's, ``self.problem.links``)."""
        return _fk(self._process, self.problem, np.asarray(q, dtype=float)[None], links)[0]

    def close(self) -> None:
        """Stop the planner process."""
        self._process.close()

    def __enter__(self) -> FabricsAgent:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fk(process: PlannerProcess, problem: FabricsProblem, qs: np.ndarray,
        links: tuple[str, ...] | None) -> np.ndarray:
    answer = process.request({"op": "fk", "q": qs.reshape(-1, problem.dof).tolist(),
                              "links": list(links or problem.links)})
    return np.asarray(answer["positions"], dtype=float)


def fabrics_forward_kinematics(task: Task, q: Any, links: tuple[str, ...] | None = None,
                               python: str | os.PathLike[str] | None = None) -> np.ndarray:
    """(B, len(links), 3) link origins [m] at joint configurations ``q`` (B, dof) from the
    forward kinematics fabrics builds for ``task`` (the URDF and links of
    :func:`problem_for`), without building the planner: the check that fabrics and MuJoCo
    see the same robot."""
    problem = problem_for(task)
    process = PlannerProcess(python)
    try:
        process.request({**problem.build, "kinematics_only": True})
        return _fk(process, problem, np.asarray(q, dtype=float), links)
    finally:
        process.close()
