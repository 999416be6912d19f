"""The planner sweep's RESULTS.md, from its cells' eval reports (:mod:`planner_table` runs
them): the planner x task table, then risk-aware MPPI against MPPI."""

from __future__ import annotations

import dataclasses
import json
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mppi_gym.evaluate.planner_table import (
    REPORT,
    RISK_EQUAL_SEQUENCES,
    Cell,
    default_settings,
    sweep_cells,
)
from mppi_gym.planners import PLANNERS

__all__ = ["CellResult", "load_results", "results_markdown", "write_results"]


@dataclasses.dataclass(frozen=True)
class CellResult:
    """What RESULTS.md says of one cell's report.

    Attributes:
        key, planner: the cell and the planner (the report's agent spec).
        env_id, env_kwargs: the world.
        episodes, successes: how many ran and succeeded.
        time_to_success: median time to success over the successes [s] (None: no success).
        act_ms: median act time over every act of the run [ms].
        seeds: the first and last seed.
        samples, horizon: K and T the planner ran with.
        machine: the report's machine (its GPU, else its CPU).
        complete: whether the run finished.
        engine: the rollout engine.
        batch_episodes: episodes planned per engine call (act times are those calls').
        stale: the planner ran with settings that are no longer its defaults.
    """

    key: str
    planner: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    episodes: int
    successes: int
    time_to_success: float | None
    act_ms: float | None
    seeds: tuple[int, int]
    samples: int | None
    horizon: int | None
    machine: str
    complete: bool
    engine: str = "mujoco"
    batch_episodes: int = 1
    stale: bool = False


def _result(key: str, planner: str, doc: Mapping[str, Any]) -> CellResult:
    (agent,) = doc["agents"]
    episodes = [e for e in doc["episodes"] if e.get("agent") == agent["label"]]
    times = [e["time_to_success"] for e in episodes
             if e.get("is_success") and e.get("time_to_success") is not None]
    summary = agent.get("summary") or {}
    act = (summary.get("act_ms") or {}).get("p50")
    config = (agent.get("settings") or {}).get("config") or {}
    seeds = [int(e["seed"]) for e in episodes] or [int(doc.get("seed", 0))]
    machine = doc.get("machine") or {}
    gpu = str(machine.get("gpu") or "").split(",")[0]
    where = gpu or f"{machine.get('cpu') or '?'}, {machine.get('cores') or '?'} cores"
    return CellResult(
        key=key, planner=planner, env_id=str(doc["env_id"]),
        env_kwargs=dict(doc.get("env_kwargs") or {}), episodes=len(episodes),
        successes=sum(bool(e.get("is_success")) for e in episodes),
        time_to_success=statistics.median(times) if times else None,
        act_ms=float(act) if act is not None else None, seeds=(min(seeds), max(seeds)),
        samples=config.get("num_samples"), horizon=config.get("horizon"),
        machine=where, complete=bool(doc.get("complete")),
        engine=str((agent.get("settings") or {}).get("engine") or "mujoco"),
        batch_episodes=int(doc.get("batch_episodes") or 1),
        stale=not default_settings(doc))


def load_results(root: Path) -> list[CellResult]:
    """Every cell report under ``root/runs`` (``<cell>__<planner>/episodes.json``)."""
    results = []
    for report in sorted((root / "runs").glob(f"*__*/{REPORT}")):
        key, planner = report.parent.name.rsplit("__", 1)
        results.append(_result(key, planner, json.loads(report.read_text())))
    return results


def _times(r: CellResult) -> tuple[str, str]:
    """The median time to success and act time of a cell, as the tables write them."""
    tts = f"{r.time_to_success:.2f} s" if r.time_to_success is not None else "-"
    return tts, (f"{r.act_ms:.1f} ms" if r.act_ms is not None else "-")


def _marks(r: CellResult) -> str:
    """What a cell's successes carry: a run that did not finish, or ran with old settings."""
    return ("" if r.complete else " (stopped)") + (" (old settings)" if r.stale else "")


def _cell_text(r: CellResult | None) -> str:
    if r is None:
        return "not run"
    tts, act = _times(r)
    return f"{r.successes}/{r.episodes}, {tts}, {act}{_marks(r)}"


def results_markdown(results: Sequence[CellResult], cells: Sequence[Cell] | None = None,
                     command: str = "python scripts/planner_sweep.py") -> str:
    """RESULTS.md: the planner x task table, then risk-aware MPPI against MPPI."""
    cells = list(cells) if cells is not None else sweep_cells()
    by = {(r.key, r.planner): r for r in results}
    def table_planners(cell: Cell) -> tuple[str, ...]:
        return tuple(p for p in cell.planners if p != RISK_EQUAL_SEQUENCES)

    planners = list(dict.fromkeys(p for c in cells for p in table_planners(c)))
    # The risk variants apart (their risk-kv runs are in the second table only).
    main = [c for c in cells if table_planners(c) == tuple(planners)]
    seeds = sorted({r.seeds for r in results})
    engines = sorted({r.engine for r in results}) or ["mujoco"]
    batched = sorted({r.batch_episodes for r in results if r.batch_episodes > 1})
    per_call = (f" With `--batch-episodes {', '.join(map(str, batched))}` an act time is that "
                "of one engine call planning that many episodes together." if batched else "")
    lines = [
        "# Every sampling planner on every task", "",
        f"Written by `{command}` from the eval reports in `runs/` (one "
        "`runs/<task>__<planner>/episodes.json` per cell, made by `mppi-gym eval ID --agent "
        f"PLANNER --engine {engines[0]} --episodes 10 --seed 9000 --no-plots`, each report "
        "holding its exact command); do not edit by hand. Engine: "
        f"{', '.join(f'`{e}`' for e in engines)}; each task's own T and planner settings, K "
        "as listed below; the sweep's seeds are 9000-9009, which no tuning used. A "
        "cell: successes / episodes, the median time to success over the successes, the "
        "median act time over all acts of the run (machine: "
        f"{', '.join(sorted({r.machine for r in results})) or '-'}; seeds run: "
        f"{', '.join(f'{a}-{b}' for a, b in seeds) or '-'}).{per_call}", "",
        "| task | " + " | ".join(planners) + " |",
        "|---|" + "---|" * len(planners)]
    for c in main:
        row = [_cell_text(by.get((c.key, p))) for p in planners]
        lines.append(f"| {c.key} | " + " | ".join(row) + " |")
    lines += ["", "K and T per task: " + ("; ".join(
        f"{c.key} {_kt(by, c)}" for c in main if _kt(by, c)) or "-") + "."]
    if len({r.machine for r in results}) > 1:  # act times compare only on one machine
        lines.append("Machine per task: " + "; ".join(
            f"{key} {', '.join(sorted({r.machine for r in results if r.key == key}))}"
            for key in dict.fromkeys(r.key for r in results)) + ".")
    lines += ["",
        "## Risk-aware MPPI against MPPI", "",
        "Where the randomized model variants disagree the most: PandaPushObjects with object "
        "E (the T shape, a random goal of the three), OmniPushBox from start B, "
        "MobilePickPlace. Risk-aware MPPI rolls each sequence out on all V variants and "
        f"weighs {_risk_rule()} (`RiskSettings`' default): `risk` at MPPI's K (K / V "
        "sequences; where K is no multiple of V, the next one: OmniPushBox 304 for 300), "
        f"`{RISK_EQUAL_SEQUENCES}` at MPPI's number of sequences (K x V rollouts, V times the "
        "work).", "",
        "| task | planner | K | successes | failure rate | median time to success | act median |",
        "|---|---|---|---|---|---|---|"]
    for c in cells:
        if not c.risk:
            continue
        for p in ("mppi", "risk", RISK_EQUAL_SEQUENCES):
            if p not in c.planners:
                continue
            r = by.get((c.key, p))
            if r is None:
                lines.append(f"| {c.key} | {p} | | not run | | | |")
                continue
            fail = 1 - r.successes / r.episodes if r.episodes else float("nan")
            tts, act = _times(r)
            lines.append(f"| {c.key} | {p} | {r.samples or '-'} | {r.successes}/{r.episodes}"
                         f"{_marks(r)} | "
                         f"{r.episodes - r.successes}/{r.episodes} ({100 * fail:.0f} %) | "
                         f"{tts} | {act} |")
    return "\n".join(lines) + "\n"


def _risk_rule() -> str:
    """What risk-aware MPPI's default settings weigh a sequence by, in words."""
    rule = PLANNERS["risk"].Settings()
    if rule.risk == "cvar":
        return (f"the CVaR of its costs (the mean of its worst {100 * rule.alpha:g} % of "
                "variants)")
    return {"mean": "its mean cost", "worst": "its worst cost"}[rule.risk]


def _kt(by: Mapping[tuple[str, str], CellResult], cell: Cell) -> str:
    found = {(r.samples, r.horizon) for p in cell.planners
             if (r := by.get((cell.key, p))) is not None and r.samples
             and p != RISK_EQUAL_SEQUENCES}
    return ", ".join(f"K {k} T {t}" for k, t in sorted(found))


def write_results(root: Path, cells: Sequence[Cell] | None = None,
                  command: str = "python scripts/planner_sweep.py") -> Path:
    """Write ``root/RESULTS.md`` from the reports under ``root/runs``; return its path."""
    path = root / "RESULTS.md"
    path.write_text(results_markdown(load_results(root), cells, command))
    return path
