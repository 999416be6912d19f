"""Does an engine compute what the ``mujoco`` reference engine computes, world by world?

:func:`check_engine` rolls the same controls out of the same state in both engines (world k
uses variant k mod V in each) and checks:

- every field (qpos, qvel, sensordata) of every world against the reference, within
  :data:`TOLERANCE` (float32 engines against float64 MuJoCo C), in at least
  :data:`MIN_WORLDS_WITHIN` of the worlds: a rare world whose contact starts one step earlier in
  float32 diverges legitimately;
- worlds with other controls end in other states (a batching bug once made all worlds equal);
- worlds with the same controls but other variants differ (variants really reach the worlds);
- a second call with new controls still matches, and differs from the first (an engine that
  replays a CUDA graph must read the controls buffer, not bake the first controls in, and must
  not hand back stale outputs).

The pieces (:func:`compare`, :func:`random_controls`, :func:`paired_controls`) work on any
arrays, so tests can call them on small models directly.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from mppi_gym.bench.variants import as_engine_input, block
from mppi_gym.engines import Engine, State

FIELDS = ("qpos", "qvel", "sensordata")
# Absolute tolerances per field, float32 against float64 over the push scene's 16 steps.
TOLERANCE: dict[str, float] = {"qpos": 1e-3, "qvel": 1e-2, "sensordata": 1e-2}
# Fields whose tolerance scales with the reference's largest magnitude (at least 1): contact
# forces in sensordata grow with the scene's masses.
RELATIVE: tuple[str, ...] = ("sensordata",)
MIN_WORLDS_WITHIN = 0.95
# Final states are told apart to 1e-6 (float32 resolution at these magnitudes).
DISTINCT_DECIMALS = 6


def random_controls(model: mujoco.MjModel, k: int, t: int, seed: int) -> np.ndarray:
    """(K, T, nu) controls uniform in each actuator's ctrlrange ([-1, 1] where unlimited)."""
    rng = np.random.default_rng(seed)
    limited = model.actuator_ctrllimited.astype(bool)
    low = np.where(limited, model.actuator_ctrlrange[:, 0], -1.0)
    high = np.where(limited, model.actuator_ctrlrange[:, 1], 1.0)
    return rng.uniform(low, high, size=(k, t, model.nu))


def paired_controls(model: mujoco.MjModel, k: int, t: int, seed: int) -> np.ndarray:
    """(K, T, nu) controls where rollouts 2j and 2j+1 share one random sequence.

    With V > 1 variants the two rollouts of a pair run other variants (k mod V differs for
    consecutive k), so a pair tells whether variants reach the worlds.
    """
    half = random_controls(model, (k + 1) // 2, t, seed)
    return np.repeat(half, 2, axis=0)[:k]


def _field(traj: Any, name: str, copy: bool = False) -> np.ndarray:
    value = traj[name] if isinstance(traj, Mapping) else getattr(traj, name)
    return np.array(value, dtype=np.float64, copy=True if copy else None)


def compare(traj: Any, ref: Any, tolerance: Mapping[str, float] = TOLERANCE,
            relative: Sequence[str] = RELATIVE) -> dict[str, Any]:
    """Per-field errors of ``traj`` against ``ref`` and the share of worlds within tolerance.

    Args:
        traj, ref: trajectories (a :class:`~mppi_gym.engines.Trajectory`, or a mapping) whose
            fields named in ``tolerance`` are (K, T, n) arrays.
        tolerance: ``field -> absolute tolerance``; only these fields are compared.
        relative: fields whose tolerance is multiplied by max(1, max |ref|).

    Returns:
        ``{field}_max_err`` and ``{field}_median_world_err`` (each world's largest error over
        T and n, then the max or median over worlds), ``worlds_within_tol`` (share of worlds
        within tolerance in every field) and ``tolerance``. NaN counts as out of tolerance.
    """
    out: dict[str, Any] = {}
    ok: np.ndarray | None = None
    for field, tol in tolerance.items():
        a, b = _field(traj, field), _field(ref, field)
        if a.shape != b.shape:
            raise ValueError(f"{field}: the trajectory has shape {a.shape} but the reference "
                             f"{b.shape}; roll both out with the same K, T and model")
        if field in relative and b.size:
            tol = tol * max(1.0, float(np.abs(b).max()))
        # initial=0: a field with no columns (a model without sensors) has no error.
        per_world = np.abs(a - b).reshape(len(a), -1).max(axis=1, initial=0.0)
        out[f"{field}_max_err"] = float(per_world.max(initial=0.0))
        out[f"{field}_median_world_err"] = float(np.median(per_world)) if len(a) else 0.0
        within = per_world <= tol  # NaN compares False: a NaN world is out of tolerance
        ok = within if ok is None else ok & within
    out["worlds_within_tol"] = float(np.mean(ok)) if ok is not None and ok.size else 1.0
    out["tolerance"] = {**tolerance, **{f"{f}_relative_to_max": True for f in relative
                                        if f in tolerance}}
    return out


def distinct_worlds(final: np.ndarray, decimals: int = DISTINCT_DECIMALS) -> int:
    """How many of the (n, nq) final states differ (rounded to ``decimals``)."""
    return int(np.unique(np.round(np.asarray(final, dtype=np.float64), decimals),
                         axis=0).shape[0])


def variant_pair_gaps(qpos: np.ndarray) -> np.ndarray:
    """(K // 2,) largest |qpos difference| between rollouts 2j and 2j+1 of (K, T, nq) ``qpos``."""
    half = len(qpos) // 2
    pairs = np.abs(qpos[0:2 * half:2] - qpos[1:2 * half:2])
    return pairs.reshape(half, -1).max(axis=1) if half else np.zeros(0)


def check_engine(engine: Engine, reference: Engine, state: State, seed: int,
                 to_input: Callable[[np.ndarray], Any] | None = None,
                 tolerance: Mapping[str, float] = TOLERANCE,
                 min_within: float = MIN_WORLDS_WITHIN) -> dict[str, Any]:
    """Check ``engine`` against ``reference`` (the ``mujoco`` engine on the same variants).

    Both engines must have the same K, T, substeps and model variants.

    Args:
        state: the start state of every world.
        seed: seeds the paired controls of the first call; ``seed + 1`` the second call's.
        to_input: (K, T, nu) float64 controls -> what ``engine.rollout`` takes; default
            :func:`~mppi_gym.bench.variants.as_engine_input` for ``engine.name``.
        tolerance, min_within: see :func:`compare` and :data:`MIN_WORLDS_WITHIN`.

    Returns:
        ``first`` and ``second`` (:func:`compare` of each call), ``distinct_final_qpos`` and
        ``expected_distinct`` (over worlds 0, 2, 4, ... which have distinct controls),
        ``variant_pairs_min_gap`` and ``variant_pairs_identical`` (with V > 1),
        ``second_differs_from_first``, ``failures`` (one sentence per failed check) and
        ``passed``.
    """
    if (engine.num_samples, engine.horizon, engine.substeps) != (
            reference.num_samples, reference.horizon, reference.substeps):
        raise ValueError("engine and reference must have the same K, T and substeps, got "
                         f"{(engine.num_samples, engine.horizon, engine.substeps)} and "
                         f"{(reference.num_samples, reference.horizon, reference.substeps)}")
    if to_input is None:
        name = engine.name
        to_input = lambda u: as_engine_input(name, u)  # noqa: E731
    m, k, t = engine.model, engine.num_samples, engine.horizon
    out: dict[str, Any] = {}
    failures: list[str] = []

    controls = paired_controls(m, k, t, seed)
    traj = engine.rollout(state, to_input(controls))
    block(traj)
    # Copies: engines hand out views of buffers that their next rollout overwrites.
    first = {f: _field(traj, f, copy=True) for f in FIELDS}
    out["first"] = compare(first, reference.rollout(state, controls), tolerance)

    # Worlds 0, 2, 4, ... have distinct controls; without actuators they cannot differ.
    final = first["qpos"][::2, -1]
    out["distinct_final_qpos"] = distinct_worlds(final)
    out["expected_distinct"] = len(final) if m.nu else None
    if m.nu and out["distinct_final_qpos"] != out["expected_distinct"]:
        failures.append(f"only {out['distinct_final_qpos']} of {len(final)} worlds with "
                        "distinct controls end in distinct states: worlds are not independent")
    if len(engine.variants) > 1 and k > 1:
        gaps = variant_pair_gaps(first["qpos"])
        out["variant_pairs_min_gap"] = float(gaps.min())
        out["variant_pairs_identical"] = int(np.sum(gaps == 0.0))
        if out["variant_pairs_identical"]:
            failures.append(f"{out['variant_pairs_identical']} of {len(gaps)} world pairs with "
                            "the same controls but other variants are identical: variants do "
                            "not reach the worlds")

    again = random_controls(m, k, t, seed + 1)
    traj2 = engine.rollout(state, to_input(again))
    block(traj2)
    second = {f: _field(traj2, f, copy=True) for f in FIELDS}
    out["second"] = compare(second, reference.rollout(state, again), tolerance)
    differs = bool(np.abs(second["qpos"] - first["qpos"]).max() > 1e-6) if m.nu else None
    out["second_differs_from_first"] = differs
    if differs is False:
        failures.append("the second call with new controls returned the first call's "
                        "trajectories: stale outputs or controls baked into a graph")

    for call in ("first", "second"):
        within = out[call]["worlds_within_tol"]
        if not within >= min_within:
            failures.append(f"{call} call: {within:.1%} of worlds within tolerance "
                            f"{dict(tolerance)} of the reference, need {min_within:.0%}")
    out["min_worlds_within_tol"] = min_within
    out["failures"] = failures
    out["passed"] = not failures
    return out
