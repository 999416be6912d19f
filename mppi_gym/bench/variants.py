"""What the benchmark times: an engine with its settings, and how to feed and wait for it.

An :class:`EngineVariant` keeps its settings as ``KEY=VALUE`` strings, not as a settings object,
because the agent benchmark applies them over each task's own settings for that engine
(``task.planner.engine(name)``), while the rollout benchmark applies them over the defaults.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mppi_gym.engines import ENGINES, Engine, Trajectory, make_engine
from mppi_gym.settings import ENGINE_SETTINGS, field_names, replace_from_strings


@dataclasses.dataclass(frozen=True)
class EngineVariant:
    """One engine and the settings it runs with.

    Attributes:
        label: the rows' name: the engine's name, or a ``--variant NAME``.
        engine: ``mujoco``, ``mjx`` or ``warp``.
        options: ``KEY=VALUE`` fields of the engine's settings class, applied in order.
    """

    label: str
    engine: str
    options: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.engine not in ENGINE_SETTINGS:
            raise ValueError(f"unknown engine {self.engine!r}; choose one of "
                             f"{', '.join(ENGINE_SETTINGS)}")
        self.settings()  # a bad key or value fails here, when the variant is written

    def settings(self, base: Any = None) -> Any:
        """The engine's settings: ``base`` (default: the class defaults) with :attr:`options`."""
        if base is None:
            base = ENGINE_SETTINGS[self.engine]()
        return replace_from_strings(base, self.options)


def engine_fields(engine: str) -> list[str]:
    """The settings fields ``--engine-option ENGINE.KEY=VALUE`` accepts for ``engine``."""
    return field_names(ENGINE_SETTINGS[engine])


def available_engines() -> list[str]:
    """mujoco always; mjx and warp where their packages are installed."""
    names = ["mujoco"]
    if importlib.util.find_spec("mujoco.mjx") is not None:
        names.append("mjx")
    if importlib.util.find_spec("warp") and importlib.util.find_spec("mujoco_warp"):
        names.append("warp")
    return [n for n in names if n in ENGINES]


def gpu_present() -> bool:
    """Whether JAX sees a GPU (then mjx and warp are worth timing by default)."""
    return any(d.platform == "gpu" for d in jax.devices())


def as_engine_input(engine: str, controls: np.ndarray) -> Any:
    """(K, T, nu) controls as the engine meets them inside MPPI: float32 on JAX's device for
    the JAX-facing engines (mjx, warp), the float64 host array for ``mujoco``."""
    if engine == "mujoco":
        return controls
    return jax.device_put(jnp.asarray(controls, dtype=jnp.float32))


def block(traj: Trajectory) -> None:
    """Wait until every array of ``traj`` is computed (device engines return early)."""
    jax.block_until_ready((traj.qpos, traj.qvel, traj.sensordata))


def host_copy(traj: Trajectory) -> dict[str, np.ndarray]:
    """float64 host copies of ``traj``'s (K, T, ...) fields: engines reuse their buffers."""
    return {f: np.array(getattr(traj, f), dtype=np.float64)
            for f in ("qpos", "qvel", "sensordata")}


def build_engine(variant: EngineVariant, variants: Sequence[Any], num_samples: int,
                 horizon: int, substeps: int, base: Any = None) -> Engine:
    """The engine of ``variant`` over the model ``variants`` (settings over ``base``)."""
    return make_engine(variant.engine, variants, num_samples, horizon, substeps,
                       settings=variant.settings(base))


def warp_info(engine: Any, traj: Trajectory) -> dict[str, Any]:
    """A warp engine's buffer sizes and use, and whether the CUDA graph and the zero-copy
    hand-off of ``traj`` (one of its rollouts) to JAX are in effect."""
    return {"device": str(engine.device), "nconmax": engine.nconmax, "njmax": engine.njmax,
            "naconmax": engine.naconmax, "cuda_graph": bool(engine.uses_cuda_graph),
            "zero_copy_to_jax": bool(engine.shares_output_buffers(traj)),
            "usage": None if engine.usage is None else dataclasses.asdict(engine.usage)}
