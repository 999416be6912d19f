"""The rollout benchmark: every engine variant x every K on one scene, bare ``engine.rollout``.

Per (scene, variant, K) row: build time, the first call (compilation, graph capture), then
``repeats`` timed calls after ``warmup`` untimed ones, all on the same random controls; memory
added by build and first call; for warp its buffer sizes and use; and, unless turned off, the
equivalence check of every non-``mujoco`` engine against a ``mujoco`` reference of the same K.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

from mppi_gym.bench.equivalence import check_engine, random_controls
from mppi_gym.bench.scenes import Scene
from mppi_gym.bench.tables import rollout_line
from mppi_gym.bench.timing import memory_probe, timed
from mppi_gym.bench.variants import (
    EngineVariant,
    as_engine_input,
    block,
    build_engine,
    warp_info,
)
from mppi_gym.engines import Engine
from mppi_gym.reports.report import IncrementalReport


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How each row is measured.

    Attributes:
        repeats: timed calls per row (>= 1).
        warmup: untimed calls after the first call (>= 0).
        seed: seeds the timed controls; ``seed + 100`` the equivalence check's.
        check: run the equivalence check of non-``mujoco`` engines against ``mujoco``.
        reference: the ``mujoco`` engine's settings for the reference (e.g. its threads).
    """

    repeats: int = 20
    warmup: int = 3
    seed: int = 0
    check: bool = True
    reference: EngineVariant = dataclasses.field(
        default_factory=lambda: EngineVariant("mujoco", "mujoco"))

    def __post_init__(self) -> None:
        if self.repeats < 1:
            raise ValueError(f"repeats must be >= 1, got {self.repeats}")
        if self.warmup < 0:
            raise ValueError(f"warmup must be >= 0, got {self.warmup}")
        if self.reference.engine != "mujoco":
            raise ValueError(f"the reference must be a mujoco engine, got "
                             f"{self.reference.engine!r}")


def bench_scene(scene: Scene, variants: Sequence[EngineVariant], ks: Sequence[int],
                options: RunOptions, report: IncrementalReport | None = None,
                echo: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """One row per (variant, K) on ``scene``, each added to ``report`` as soon as it is done.

    Returns:
        the rows (see :func:`bench_one`).
    """
    rows = []
    for k in ks:
        controls = random_controls(scene.model, k, scene.horizon, options.seed)
        reference: Engine | None = None
        try:
            if options.check and any(v.engine != "mujoco" for v in variants):
                reference = build_engine(options.reference, scene.variants, k, scene.horizon,
                                         scene.substeps)
            for variant in variants:
                row = bench_one(scene, variant, controls, reference, options)
                rows.append(row)
                if report is not None:
                    report.add("rollout", row)
                echo(rollout_line(row))
        finally:
            if reference is not None:
                reference.close()
    return rows


def bench_one(scene: Scene, variant: EngineVariant, controls: Any, reference: Engine | None,
              options: RunOptions) -> dict[str, Any]:
    """Time one variant on (K, T, nu) ``controls``; errors go into the row, not up.

    Returns:
        ``scene, engine, variant, settings, K, T, substeps, V, dt, build_s, first_call_s,
        memory``, the :func:`~mppi_gym.bench.timing.timed` keys (``median_ms``, ...),
        ``ms_per_physics_step``; ``warp`` for warp engines, ``check`` when checked against
        ``reference``; ``error`` and ``traceback`` instead when something failed.
    """
    k = len(controls)
    row: dict[str, Any] = {"scene": scene.name, "engine": variant.engine,
                           "variant": variant.label, "K": k, "T": scene.horizon,
                           "substeps": scene.substeps, "V": len(scene.variants),
                           "dt": float(scene.model.opt.timestep)}
    engine = None
    try:
        row["settings"] = dataclasses.asdict(variant.settings())
        with memory_probe(row):
            start = time.perf_counter()
            engine = build_engine(variant, scene.variants, k, scene.horizon, scene.substeps)
            row["build_s"] = time.perf_counter() - start
            u = as_engine_input(variant.engine, controls)
            start = time.perf_counter()
            block(engine.rollout(scene.state, u))
            row["first_call_s"] = time.perf_counter() - start
            for _ in range(options.warmup):
                block(engine.rollout(scene.state, u))

        def call(engine: Engine = engine, u: Any = u) -> None:
            block(engine.rollout(scene.state, u))

        row.update(timed(call, options.repeats))
        row["ms_per_physics_step"] = row["median_ms"] / (scene.horizon * scene.substeps)
        if variant.engine == "warp":
            row["warp"] = warp_info(engine, engine.rollout(scene.state, u))
        if reference is not None and variant.engine != "mujoco":
            row["check"] = check_engine(engine, reference, scene.state, options.seed + 100)
    except Exception as err:  # one failing engine must not cost the other measurements
        row["error"] = f"{type(err).__name__}: {err}"
        row["traceback"] = traceback.format_exc(limit=6)
    finally:
        if engine is not None:
            engine.close()
    return row
