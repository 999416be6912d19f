"""What the planners share beside the base class: the observation as an array, a trajectory
as JAX takes it fastest, the stage timer's mark, the message of a plan without a finite
rollout."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from mppi_gym.engines import Trajectory

__all__ = ["as_observation", "checked_observation", "handed_to_jax", "mark", "no_finite_rollout"]


def as_observation(obs: Any) -> np.ndarray:
    """``obs`` as a float64 array; anything that is not real numbers is refused by name."""
    if isinstance(obs, np.ndarray) and np.iscomplexobj(obs):
        raise TypeError(f"observation must hold real numbers, got dtype {obs.dtype}")
    try:
        # Integers are numbers: an int observation plans exactly as the same floats.
        return np.asarray(obs, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as err:
        raise TypeError(f"observation must be an array of numbers (the env's observation), "
                        f"got {type(obs).__name__}: {err}") from None


def mark(timer: Callable[[str, float], None], stage: str, since: float) -> float:
    """Report ``stage`` as having taken the time since ``since``; returns now."""
    now = time.perf_counter()
    timer(stage, now - since)
    return now


def no_finite_rollout(name: str, state_bound: float, all_diverged: bool, qvel: np.ndarray
                      ) -> str:
    """Why no rollout of the last plan had a finite cost, and what to check."""
    if all_diverged:
        return (f"every {name} rollout diverged (NaN or |state| > state_bound="
                f"{state_bound:g}, or MuJoCo reset an unstable simulation) "
                f"from this state (max |qvel| {np.max(np.abs(qvel)):.3g}); check "
                "the observation, and the model's timestep and solver")
    return (f"every {name} rollout has a NaN or infinite cost; check the cost terms "
            "and the state for NaN")


def handed_to_jax(traj: Trajectory) -> Trajectory:
    """``traj`` with its NumPy arrays (the ``mujoco`` engine's strided float64 views) made
    contiguous in JAX's float dtype, values unchanged: JAX converts such arrays element by
    element, ~15x slower than NumPy's cast (4 ms of a 30 ms PointNav plan at K 1024); a
    contiguous array of its own dtype it takes as it is."""
    if not isinstance(traj.qpos, np.ndarray):
        return traj  # already on the device (mjx, warp)

    def cast(x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x, dtype=jax.dtypes.canonicalize_dtype(x.dtype))

    return dataclasses.replace(traj, qpos=cast(traj.qpos), qvel=cast(traj.qvel),
                               sensordata=cast(traj.sensordata))


def checked_observation(obs: Any, obs_dim: int, task_name: str) -> np.ndarray:
    """One observation (obs_dim,) as a float64 array; a wrong shape or a NaN / inf entry is
    refused by name (the planner's input check)."""
    obs = as_observation(obs)
    if obs.shape != (obs_dim,):
        raise ValueError(
            f"observation has shape {obs.shape}, expected {(obs_dim,)} for task {task_name}; "
            "pass the env's observation unchanged (use predict() for a batch)")
    if not np.all(np.isfinite(obs)):
        bad = np.flatnonzero(~np.isfinite(obs)).tolist()
        raise ValueError(f"observation holds NaN or inf at indices {bad}: the state estimate "
                         "is broken; reset the environment or fix the sensor pipeline")
    return obs
