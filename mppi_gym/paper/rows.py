"""The paper's experiments as data: one :class:`PaperRow` per row of its tables.

Every experiment of ``../shared/paper/EXPERIMENTS.md`` that has a task here is listed in
:data:`EXPERIMENTS`, with the paper's numbers (units and spread as the paper gives them), the
registered id and ``gym.make`` options of each row, and the episodes and seeds it runs on. The
seeds are those of the committed runs (``benchmarks/NOTES.md``), so that those runs can be
imported (:mod:`~mppi_gym.paper.runs`) rather than re-made.

A row compares the paper's numbers with ours column by column (:data:`COLUMNS`): success,
time to goal (each task's own time metric), final cost, path length, clearance and solver time
(our ``act`` time, a whole MPPI iteration; fabrics' own solve time for the fabrics rows).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

__all__ = ["COLUMNS", "EXPERIMENTS", "Experiment", "PaperRow", "PaperValue", "RowRun",
           "all_rows", "find_rows", "row"]

# The columns of every table: (key, heading). "time" is each row's own time metric.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("success", "success"), ("time", "time to goal [s]"), ("final_cost", "final cost"),
    ("path_length", "path length [m]"), ("clearance", "min clearance [m]"),
    ("solver_ms", "solver / act time [ms]"))


@dataclasses.dataclass(frozen=True)
class PaperValue:
    """One number of the paper: ``value`` [``unit``], ``spread`` its ± where the paper gives
    one; ``note`` what else the paper says of it (``"about"``, ``"5 runs"``)."""

    value: float
    unit: str = ""
    spread: float | None = None
    note: str = ""

    def text(self) -> str:
        """E.g. ``9.66 ± 0.84 s (5 runs)``."""
        out = f"{self.value:g}" + (f" ± {self.spread:g}" if self.spread is not None else "")
        out += f" {self.unit}" if self.unit else ""
        return out + (f" ({self.note})" if self.note else "")


@dataclasses.dataclass(frozen=True)
class RowRun:
    """How a row runs on one engine where that differs from the row's own settings (None:
    the row's). ``samples`` is K (None: the task's default); ``env_kwargs`` are added to the
    row's ``gym.make`` options."""

    episodes: int | None = None
    seed: int | None = None
    samples: int | None = None
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)


def _frozen(mapping: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(mapping or {}))


@dataclasses.dataclass(frozen=True)
class PaperRow:
    """One row of one of the paper's tables.

    Attributes:
        key: the row's name, e.g. ``"4_panda_push_pose1"``; its runs are
            ``runs/<key>_<engine>.json``.
        experiment: the experiment's number in EXPERIMENTS.md.
        label: what the row is within the experiment (``"Pose 1"``, ``"object A, goal 0"``).
        env_id, env_kwargs: the registered id and its ``gym.make`` options.
        episodes, seed: episodes ``seed, seed + 1, ...``; MPPI's noise is seeded with ``seed``
            too (as ``mppi-gym run --seed`` does).
        agent: ``"mppi"``, or ``"fabrics"`` for the paper's motion-planning baseline.
        paper: the paper's numbers, by column of :data:`COLUMNS`.
        time_metric: our metric that the "time" column shows (``info`` key).
        metrics: our metric for each other column that the row reports (``info`` key).
        group: rows whose episodes add up to one of the paper's numbers (exp. 5: an object's
            three goals); None: the row stands alone.
        engines: per-engine settings over the row's (:class:`RowRun`).
        note: what a reader must know to compare the row (an episode cap, another K).
    """

    key: str
    experiment: int
    label: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    episodes: int
    seed: int
    paper: Mapping[str, PaperValue]
    time_metric: str
    metrics: Mapping[str, str]
    agent: str = "mppi"
    group: str | None = None
    engines: Mapping[str, RowRun] = dataclasses.field(default_factory=dict)
    note: str = ""

    def run_for(self, engine: str) -> RowRun:
        """The row's settings on ``engine``: its own, with that engine's :class:`RowRun` over
        them."""
        own = self.engines.get(engine, RowRun())
        return RowRun(episodes=own.episodes or self.episodes,
                      seed=self.seed if own.seed is None else own.seed, samples=own.samples,
                      env_kwargs=_frozen({**self.env_kwargs, **own.env_kwargs}))


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One experiment of EXPERIMENTS.md: its number, title, the paper's setup, what the paper
    compares it with that has no task here, and its rows."""

    number: int
    title: str
    setup: str
    rows: tuple[PaperRow, ...]
    baselines: str = ""


def row(key: str, experiment: int, label: str, env_id: str, *, episodes: int, seed: int,
        paper: Mapping[str, PaperValue], time_metric: str, metrics: Mapping[str, str] | None = None,
        env_kwargs: Mapping[str, Any] | None = None, agent: str = "mppi",
        group: str | None = None, engines: Mapping[str, RowRun] | None = None,
        note: str = "") -> PaperRow:
    """A :class:`PaperRow` with read-only mappings."""
    return PaperRow(key, experiment, label, env_id, _frozen(env_kwargs), episodes, seed,
                    _frozen(paper), time_metric, _frozen(metrics), agent, group,
                    _frozen(engines), note)


def _s(value: float, spread: float | None = None, note: str = "") -> PaperValue:
    return PaperValue(value, "s", spread, note)


def _ms(value: float) -> PaperValue:
    return PaperValue(value, "ms", None, "solver time")


def _pct(value: float) -> PaperValue:
    return PaperValue(value, "%", None, "of 30 pushes")


NAV = {"path_length": "path_length", "clearance": "min_clearance"}
PUSH = {"final_cost": "final_cost"}
WARP_K = {"warp": RowRun(samples=500)}  # the paper's K for the Panda tables (exp. 2, 4, 5)
# The mobile tasks on a GPU: K 1024, as scripts/mobile_device.sh runs them.
MOBILE_WARP = {"warp": RowRun(samples=1024)}
FABRICS_NOTE = ("optimization fabrics 0.10.0 with the settings of its own examples (the paper "
                "gives none), in its own environment (scripts/fabrics_env.sh)")
CAP_30S = ("30 s episodes (max_episode_steps 750): the registered cap censors fabrics' slower "
           "arrivals, so this is the row to hold against the paper's fabrics time")


def _nav(number: int, name: str, env_id: str, mppi: Mapping[str, PaperValue],
         fabrics: Mapping[str, PaperValue], cap: str,
         engines: Mapping[str, RowRun] | None = None) -> tuple[PaperRow, ...]:
    common: dict[str, Any] = {"episodes": 100, "seed": 0, "time_metric": "time_to_goal",
                              "metrics": NAV}
    return (
        row(f"{number}_{name}", number, "MPPI", env_id, paper=mppi, engines=engines, **common),
        row(f"{number}_{name}_fabrics", number, f"fabrics, registered cap ({cap})", env_id,
            paper=fabrics, agent="fabrics", note=FABRICS_NOTE, **common),
        row(f"{number}_{name}_fabrics_30s", number, "fabrics, 30 s episodes", env_id,
            paper=fabrics, agent="fabrics", env_kwargs={"max_episode_steps": 750},
            note=CAP_30S, **common),
    )


def _objects() -> tuple[PaperRow, ...]:
    paper = {"A": 100.0, "B": 93.3, "C": 96.7, "D": 100.0, "E": 66.7}
    return tuple(
        row(f"5_objects_{obj}{goal}", 5, f"object {obj}, goal {goal}",
            "mppi_gym/PandaPushObjects-v0", env_kwargs={"object": obj, "goal": goal},
            episodes=10, seed=0, group=f"object {obj}",
            paper={"success": _pct(value), "time": _s(3.0, note="about, per push")},
            time_metric="completion_time", engines=WARP_K)
        for obj, value in paper.items() for goal in range(3))


def _mobile(number: int, name: str, env_id: str, seed: int,
            paper: Mapping[str, PaperValue], note: str = "") -> tuple[PaperRow, ...]:
    return tuple(
        row(f"{number}_{name}_{start}", number, f"Pose {start}", env_id,
            env_kwargs={"start": start}, episodes=20, seed=seed, paper={"time": paper[start]},
            time_metric="time_to_success", engines=MOBILE_WARP, note=note)
        for start in ("A", "B"))


EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(1, "Point robot (3 DOF holonomic) navigation",
               "5 random obstacles and a random goal, N = 100 runs; RTX 3070 Ti, IsaacGym",
               _nav(1, "point_nav", "mppi_gym/PointNav-v0",
                    {"time": _s(2.7), "solver_ms": _ms(55.0)},
                    {"time": _s(7.4), "solver_ms": _ms(1.0)}, "10 s"),
               baselines="paper's ForcesPro MPC: 6.1 s, 2.5 ms (no MPC baseline here); the "
                         "paper shows path length and clearance only as plots"),
    Experiment(2, "Panda (7 DOF) reaching",
               "5 random sphere obstacles and a random goal, N = 100 runs",
               _nav(2, "panda_reach", "mppi_gym/PandaReach-v0",
                    {"time": _s(0.8), "solver_ms": _ms(63.0)},
                    {"time": _s(9.6), "solver_ms": _ms(1.4)}, "4 s", WARP_K),
               baselines="paper's ForcesPro MPC: 4.2 s, 51 ms (no MPC baseline here)"),
    Experiment(3, "Mobile manipulator (12 DOF, torque control): pick a cube, place it",
               "K = 750, 25 Hz, 10 runs", (
                   row("3_mobile_pick_place", 3, "pick and place",
                       "mppi_gym/MobilePickPlace-v0", episodes=10, seed=1000,
                       paper={"time": _s(15.67, 7.21, "10 runs")},
                       time_metric="time_to_success",
                       engines={"mujoco": RowRun(episodes=10, seed=0, samples=256,
                                                 env_kwargs={"max_episode_steps": 375}),
                                "warp": RowRun(samples=1024)},
                       note="on the CPU K 256 (the task's default, 1024, is meant for a GPU) "
                            "and episodes capped at 15 s, so the times are censored at 15 s; "
                            "on warp K 1024 with the registered 30 s"),
               )),
    Experiment(4, "Panda + stick pushes a block to Pose 1 (0 deg) and Pose 2 (90 deg)",
               "K = 500, T = 8; final cost 1.5(|dx|+|dy|)+0.01|dpsi|", tuple(
                   row(f"4_panda_push_pose{pose}", 4, f"Pose {pose}", "mppi_gym/PandaPush-v0",
                       env_kwargs={"goal_pose": pose}, episodes=20, seed=0,
                       paper={"final_cost": PaperValue(cost, "", spread),
                              "time": _s(8.0, note="about, per task")},
                       time_metric="completion_time", metrics=PUSH, engines=WARP_K)
                   for pose, cost, spread in ((1, 0.029, 0.09), (2, 0.03, 0.12))),
               baselines="paper's baseline (Arruda et al.): final cost 0.057 / 0.079, "
                         "about 4 min per task"),
    Experiment(5, "Panda pushes 5 objects (A-E) to 3 goal poses, 10 pushes each",
               "K = 500, T = 8; mass/friction ±30 %, table friction ±90 %, size sigma 2 mm; "
               "success within 0.05 m and 0.17 rad", _objects(),
               baselines="paper's baseline (Cong et al.): 93.5, 90.9, 93.9, 91.6, 89.5 %, "
                         "about 24 s per task"),
    Experiment(6, "Omnidirectional base pushes a box to a goal without touching obstacles",
               "K = 300, T = 8; success within 5 cm and 0.17 rad, no obstacle contact",
               _mobile(6, "omni_push_box", "mppi_gym/OmniPushBox-v0", 2000,
                       {"A": _s(9.66, 0.84, "5 runs"), "B": _s(12.84, 0.564, "5 runs")},
                       note="seeds 2000-2019: 1000-1019 were traced while tuning the cost; "
                            "T 20 came after seed 2018 of a T 16 run on 2000-2019 stalled, so "
                            "seeds 3000-3019 re-check it: A 20/20, 2.75 ± 0.50 s; B 20/20, "
                            "4.19 ± 0.89 s (benchmarks/cpu/omni_push_box_<A|B>_mujoco_seed3000"
                            ".json)")),
    Experiment(7, "Omnidirectional base rolls a sphere between two walls",
               "K = 300, T = 8; wall contacts allowed",
               _mobile(7, "omni_push_sphere", "mppi_gym/OmniPushSphere-v0", 1000,
                       {"A": _s(8.76, 0.38, "5 runs"), "B": _s(7.45, 0.59, "5 runs")})),
    Experiment(8, "Differential-drive robot pushes a box",
               "K = 400, T = 12; mass/friction ±30 %, size sigma 5 mm",
               _mobile(8, "diff_drive_push_box", "mppi_gym/DiffDrivePushBox-v0", 2000,
                       {"A": _s(18.31, note="one time for the experiment"),
                        "B": _s(18.31, note="one time for the experiment")},
                       note="seeds 2000-2019: 1000-1013 were traced while tuning the cost; "
                            "start B's w_Op 5 came after a run on 2000-2019, so seeds "
                            "3000-3019 re-check it: 20/20, 6.27 ± 2.40 s "
                            "(benchmarks/cpu/diff_drive_push_box_B_mujoco_seed3000.json)")),
)


def all_rows() -> tuple[PaperRow, ...]:
    """Every row of every experiment, in the paper's order."""
    return tuple(r for e in EXPERIMENTS for r in e.rows)


def find_rows(selection: str | None) -> tuple[PaperRow, ...]:
    """The rows a comma list names: row keys (``1_point_nav``) or experiment numbers (``5``);
    None or empty: every row. A ValueError names an unknown item and the valid ones."""
    rows = all_rows()
    if not selection:
        return rows
    chosen: list[PaperRow] = []
    for item in (s.strip() for s in selection.split(",")):
        if not item:
            continue
        hits = [r for r in rows if r.key == item or str(r.experiment) == item]
        if not hits:
            raise ValueError(f"unknown row {item!r}; rows are experiment numbers "
                             f"{', '.join(str(e.number) for e in EXPERIMENTS)} or keys "
                             f"{', '.join(r.key for r in rows)}")
        chosen.extend(h for h in hits if h not in chosen)
    return tuple(chosen)
