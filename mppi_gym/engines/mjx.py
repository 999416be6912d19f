"""MJX engine: pure JAX, ``vmap`` over the K samples and ``lax.scan`` over the horizon.

Portable (CPU, GPU, TPU) and differentiable, but on a CPU far too slow for contact scenes: use it
on a GPU, or on a CPU only for tiny models. Variants enter as batched model fields: only the
fields that differ between variants are batched, the rest is shared by every sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mppi_gym.engines.base import (
    Engine,
    FieldEdits,
    State,
    Trajectory,
)
from mppi_gym.engines.mjx_import import mjx  # MJX's import-time prints go to stderr
from mppi_gym.engines.model_edits import apply_edits, copies_with_solver_iterations
from mppi_gym.settings import MjxSettings


def _batched_model(models: Sequence[mjx.Model], num_samples: int) -> tuple[mjx.Model, Any]:
    """Model whose differing leaves are stacked to (K, ...) and the vmap in_axes for it."""
    leaves = [jax.tree_util.tree_leaves(m) for m in models]
    treedef = jax.tree_util.tree_structure(models[0])
    index = np.arange(num_samples) % len(models)
    out_leaves: list[Any] = []
    axes: list[int | None] = []
    for per_variant in zip(*leaves, strict=True):
        first = np.asarray(per_variant[0])
        same = all(np.array_equal(first, np.asarray(x)) for x in per_variant[1:])
        if same:
            out_leaves.append(per_variant[0])
            axes.append(None)
        else:
            stacked = jnp.stack(per_variant)
            out_leaves.append(stacked[index])
            axes.append(0)
    return (jax.tree_util.tree_unflatten(treedef, out_leaves),
            jax.tree_util.tree_unflatten(treedef, axes))


def _tree_bytes(tree: Any) -> int:
    return sum(int(leaf.nbytes) if hasattr(leaf, "nbytes") else np.asarray(leaf).nbytes
               for leaf in jax.tree_util.tree_leaves(tree))


def _varying_bytes(models: Sequence[mjx.Model]) -> int:
    """Bytes per sample of the model leaves that differ between variants (batched to K)."""
    leaves = [jax.tree_util.tree_leaves(m) for m in models]
    return sum(int(np.asarray(group[0]).nbytes) for group in zip(*leaves, strict=True)
               if any(not np.array_equal(np.asarray(group[0]), np.asarray(x))
                      for x in group[1:]))


class MjxEngine(Engine):
    """Rolls out with MJX; the rollout is one jitted function of (model, qpos, qvel, controls).

    Settings: :class:`~mppi_gym.settings.MjxSettings` (the solver's iteration caps for the
    engine's copies).
    """

    name = "mjx"
    Settings = MjxSettings
    settings: MjxSettings

    def __init__(
        self,
        variants: Sequence[mujoco.MjModel],
        num_samples: int,
        horizon: int,
        substeps: int = 1,
        settings: MjxSettings | None = None,
    ) -> None:
        super().__init__(variants, num_samples, horizon, substeps, settings)
        self._mj_variants = copies_with_solver_iterations(
            self.variants, self.settings.iterations, self.settings.ls_iterations)
        models = [mjx.put_model(m) for m in self._mj_variants]
        self._data0 = mjx.make_data(models[0])
        # Per sample: the scan's Data carry (in and out) and the model fields that vary.
        self._sample_bytes = 2 * _tree_bytes(self._data0) + _varying_bytes(models)
        self.check_memory()
        self.mjx_model, self._axes = _batched_model(models, self.num_samples)
        self._rollout = jax.jit(self._make_rollout(self._axes))

    def memory_estimate(self) -> int:
        m = self.model
        recorded = 4 * self.num_samples * self.horizon * (m.nq + m.nv + m.nsensordata)
        return recorded + self.num_samples * self._sample_bytes

    def available_memory(self) -> int | None:
        stats = self._data0.qpos.devices().pop().memory_stats()
        if stats and "bytes_limit" in stats:
            return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
        return super().available_memory()  # a CPU device: host memory

    def _make_rollout(self, axes: Any):
        substeps = self.substeps
        data0 = self._data0

        def one(model: mjx.Model, qpos: jax.Array, qvel: jax.Array, controls: jax.Array):
            data = data0.replace(qpos=qpos, qvel=qvel)
            data = mjx.forward(model, data)

            def control_step(d, u):
                # A step's sensors are computed before it integrates: those of this control
                # step's first physics step read the state the previous control produced.
                d = mjx.step(model, d.replace(ctrl=u))
                entry_sensors = d.sensordata
                d = jax.lax.fori_loop(1, substeps, lambda _, x: mjx.step(model, x), d)
                return d, (d.qpos, d.qvel, entry_sensors)

            last, (qpos_t, qvel_t, entry) = jax.lax.scan(control_step, data, controls)
            # The sensors at x_T, with the last control held (as the mujoco engine's extra
            # physics step computes them): the cost of step t reads x_{t+1}.
            final = mjx.forward(model, last).sensordata
            return qpos_t, qvel_t, jnp.concatenate([entry[1:], final[None]], axis=0)

        batched = jax.vmap(one, in_axes=(axes, None, None, 0))
        return batched

    def rollout(self, state: State, controls: Any) -> Trajectory:
        self.check_inputs(state, controls)
        qpos, qvel, sensordata = self._rollout(
            self.mjx_model,
            jnp.asarray(state.qpos, dtype=self._data0.qpos.dtype),
            jnp.asarray(state.qvel, dtype=self._data0.qvel.dtype),
            jnp.asarray(controls, dtype=self._data0.ctrl.dtype),
        )
        return Trajectory(qpos=qpos, qvel=qvel, sensordata=sensordata, layout=self.layout)

    def set_fields(self, edits: FieldEdits) -> None:
        # Scene edits are rare (once per episode): edit the MjModels and put them again, which
        # keeps every derived MJX field consistent. The jitted rollout is reused (same shapes).
        for m in self._mj_variants:
            apply_edits(m, edits)
        models = [mjx.put_model(m) for m in self._mj_variants]
        self.mjx_model, axes = _batched_model(models, self.num_samples)
        # None marks a shared leaf, so the structure says which leaves are batched.
        if str(jax.tree_util.tree_structure(axes)) != str(jax.tree_util.tree_structure(self._axes)):
            self._axes = axes
            self._rollout = jax.jit(self._make_rollout(axes))
