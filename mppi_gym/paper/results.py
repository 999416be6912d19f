"""The paper's tables from the per-row runs: ``results.json`` and ``RESULTS.md``.

:func:`collect` reads every run under ``OUT/runs`` and lays the experiments out row by row:
for each row the paper's numbers, and for each engine (always ``mujoco`` and ``warp``, and any
other engine or K that has a run) either our numbers or "not run" with the reason (no run, a
stale run whose settings are no longer the row's, the committed runs that were refused on
import). Nothing is dropped. :func:`markdown` writes the same as tables; neither holds a date
of its own, so the same runs give the same files.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mppi_gym.paper.rows import COLUMNS, EXPERIMENTS, PaperRow
from mppi_gym.paper.runs import check_record, load_json, resolve_settings

__all__ = ["SHOWN_ENGINES", "collect", "markdown", "run_metrics"]

SHOWN_ENGINES = ("mujoco", "warp")  # engines every MPPI row has a line for, run or not


def _stat(values: Sequence[Any]) -> dict[str, float] | None:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if not v.size:
        return None
    return {"mean": float(v.mean()), "std": float(v.std()), "count": int(v.size)}


def run_metrics(row: PaperRow, episodes: Sequence[Mapping[str, Any]],
                doc: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Our numbers of the columns for these episodes: successes, and mean/std/count of each
    column's metric over the episodes that have it; ``solver_ms`` from ``doc``'s summary (the
    act time) or, for fabrics, its own solve time."""
    out: dict[str, Any] = {
        "episodes": len(episodes),
        "successes": int(sum(bool(e.get("is_success")) for e in episodes)),
        "contact_episodes": (int(sum(float(e.get("contact_count") or 0) > 0 for e in episodes))
                             if any("contact_count" in e for e in episodes) else None),
        "time": _stat([e.get(row.time_metric) for e in episodes]),
    }
    for column, metric in row.metrics.items():
        out[column] = _stat([e.get(metric) for e in episodes])
    if doc is not None:
        act = (doc.get("summary") or {}).get("act_ms") or {}
        out["act_ms"] = {k: act[k] for k in ("median", "p95") if k in act} or None
        solver = doc.get("solver_ms")
        out["solver_ms"] = ({k: solver[k] for k in ("median", "p95") if k in solver}
                            if isinstance(solver, Mapping) else None)
    return out


def _machine(machine: Mapping[str, Any] | None) -> str:
    if not machine:
        return "?"
    cpu = str(machine.get("cpu") or "?").replace("(R)", "").replace("  ", " ")
    text = f"{cpu}, {machine.get('cores')} cores"
    text = f"{machine['gpu']} ({text})" if machine.get("gpu") else text
    # Which MuJoCo simulated it: rows of two generations sit side by side while one is re-made.
    version = (machine.get("versions") or {}).get("mujoco")
    return f"{text}; mujoco {version}" if version else text


def _line(row: PaperRow, engine: str, file: Path | None, samples: int | None,
          refused: Sequence[Mapping[str, Any]], out: Path, quick: bool) -> dict[str, Any]:
    """One engine's line of a row: our numbers, or why there are none."""
    s = resolve_settings(row, engine, samples, quick)
    line: dict[str, Any] = {"engine": s.engine, "settings": s.as_dict(), "status": "not run",
                            "file": None, "reasons": []}
    line["refused"] = [dict(r) for r in refused if r["row"] == row.key
                       and r["engine"] == s.engine]
    if file is None:
        line["reasons"] = ["no run"]
        return line
    line["file"] = str(file.relative_to(out))
    try:
        doc = load_json(file)
    except ValueError as err:
        line["reasons"] = [str(err)]
        return line
    reasons = check_record(doc, s)
    if reasons:
        line.update(status="stale", reasons=reasons)
        return line
    source = dict((doc.get("paper_row") or {}).get("source") or {})
    line.update(status="run", date=doc.get("date"), command=doc.get("command"),
                machine=_machine(doc.get("machine")), source=source,
                metrics=run_metrics(row, doc.get("episodes") or [], doc),
                episode_records=doc.get("episodes") or [])
    return line


def _row_files(out: Path, row: PaperRow) -> dict[tuple[str, int | None], Path]:
    """``(engine, K or None for the row's own)`` -> file, for every run of ``row``."""
    found: dict[tuple[str, int | None], Path] = {}
    for path in sorted((out / "runs").glob(f"{row.key}_*.json")):
        tail = path.stem[len(row.key) + 1:]
        engine, _, k = tail.partition("_k")
        if "_" in engine or (k and not k.isdigit()):
            continue  # another row whose key starts with this one's
        found[(engine, int(k) if k else None)] = path
    return found


def collect(out: Path, refused: Sequence[Mapping[str, Any]] = (),
            quick: bool = False) -> dict[str, Any]:
    """Every experiment, row and engine line from the runs under ``out`` (see module doc);
    ``quick``: the rows' ``--quick`` settings (a smoke check's folder)."""
    experiments = []
    for exp in EXPERIMENTS:
        rows = []
        for row in exp.rows:
            files = _row_files(out, row)
            keys: list[tuple[str, int | None]] = (
                [("fabrics", None)] if row.agent == "fabrics"
                else [(e, None) for e in SHOWN_ENGINES])
            keys += sorted((k for k in files if k not in keys), key=lambda k: (k[0], k[1] or 0))
            lines = [_line(row, e, files.get((e, k)), k, refused, out, quick)
                     for e, k in keys]
            rows.append({"key": row.key, "label": row.label, "env_id": row.env_id,
                         "env_kwargs": dict(row.env_kwargs), "agent": row.agent,
                         "group": row.group, "time_metric": row.time_metric,
                         "note": row.note, "row": row,
                         "paper": {c: {"value": v.value, "unit": v.unit, "spread": v.spread,
                                       "note": v.note, "text": v.text()}
                                   for c, v in row.paper.items()},
                         "lines": lines})
        names = {r.key for r in exp.rows}
        experiments.append({"number": exp.number, "title": exp.title, "setup": exp.setup,
                            "baselines": exp.baselines, "rows": rows,
                            "groups": _groups(rows),
                            "refused": [dict(r) for r in refused if r["row"] in names]})
    return {"quick": quick, "experiments": experiments}


def _groups(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows that add up to one paper number (exp. 5): their episodes pooled per engine line,
    where every row of the group has that line run."""
    names = list(dict.fromkeys(r["group"] for r in rows if r["group"]))
    out = []
    for name in names:
        members = [r for r in rows if r["group"] == name]
        lines = []
        for i, first in enumerate(members[0]["lines"]):
            same = [next((ln for ln in m["lines"] if ln["settings"]["engine"]
                          == first["settings"]["engine"] and ln["settings"]["samples"]
                          == first["settings"]["samples"]), None) for m in members]
            runs = [ln for ln in same if ln is not None and ln["status"] == "run"]
            line = {"engine": first["engine"], "settings": first["settings"],
                    "rows_run": len(runs), "rows": len(members), "index": i}
            if len(runs) == len(members):
                pooled = [e for ln in runs for e in ln["episode_records"]]
                line["metrics"] = run_metrics(members[0]["row"], pooled)
                medians = [ln["metrics"]["act_ms"]["median"] for ln in runs
                           if ln["metrics"].get("act_ms")]
                line["metrics"]["act_ms_range"] = ([min(medians), max(medians)] if medians
                                                   else None)
                line["machine"] = runs[0]["machine"]
            lines.append(line)
        out.append({"name": name, "paper": members[0]["paper"], "lines": lines})
    return out


def public(results: dict[str, Any]) -> dict[str, Any]:
    """``results`` without the in-memory parts (the row objects, the episode records)."""
    def strip(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k not in ("row", "episode_records")}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x

    return strip(results)


# --------------------------------------------------------------------------- markdown


def _fmt(stat: Mapping[str, float] | None, digits: int, n: int | None = None) -> str:
    if not stat:
        return "-"
    text = f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"
    return text + (f" (n {stat['count']})" if n is not None and stat["count"] != n else "")


DIGITS = {"time": 2, "final_cost": 4, "path_length": 2, "clearance": 3}


def _cells(metrics: Mapping[str, Any], columns: Sequence[str], agent: str) -> list[str]:
    n = metrics["episodes"]
    cells = []
    for c in columns:
        if c == "success":
            text = f"{metrics['successes']}/{n} ({100 * metrics['successes'] / n:.1f} %)"
            if metrics.get("contact_episodes"):
                text += f", contact in {metrics['contact_episodes']}"
            cells.append(text)
        elif c == "solver_ms":
            act, solver = metrics.get("act_ms"), metrics.get("solver_ms")
            if agent == "fabrics" and solver:
                cells.append(f"{solver['median']:.2f} (act {act['median']:.2f})" if act
                             else f"{solver['median']:.2f}")
            elif act:
                cells.append(f"{act['median']:.1f} (p95 {act['p95']:.1f})")
            elif metrics.get("act_ms_range"):
                low, high = metrics["act_ms_range"]
                cells.append(f"{low:.1f}-{high:.1f} (the rows' medians)")
            else:
                cells.append("-")
        else:
            cells.append(_fmt(metrics.get(c), DIGITS[c], n))
    return cells


def _settings_text(s: Mapping[str, Any]) -> str:
    if s["samples"] is None:
        return s["engine"]
    return f"{s['engine']}, K {s['samples']}, T {s['horizon']}"


def _from(line: Mapping[str, Any]) -> str:
    src = line.get("source") or {}
    text = f"[{line['file']}]({line['file']})"
    if src.get("kind") == "import":
        text += f" ← {src.get('path')}" + (f" @ {src['commit']}" if src.get("commit") else "")
    elif src.get("commit"):
        text += f" (run at {src['commit']})"
    return text + f", {str(line.get('date') or '?')[:10]}"


def _not_run(line: Mapping[str, Any]) -> str:
    text = "stale: " + "; ".join(line["reasons"]) if line["status"] == "stale" else "not run"
    if line["refused"]:
        text += " (a committed run was refused, see below)"
    return text


def _table(exp: Mapping[str, Any], columns: Sequence[str], heads: Mapping[str, str]) -> list[str]:
    out = ["| row | engine, K, T | machine | episodes | " + " | ".join(heads[c] for c in columns)
           + " | run |", "|" + "---|" * (len(columns) + 5)]
    for r in exp["rows"]:
        paper = [r["paper"][c]["text"] if c in r["paper"] else "-" for c in columns]
        if not r["group"]:  # a group's paper numbers are in its own table
            out.append(f"| {r['label']}: **paper** | IsaacGym | RTX 3070 Ti laptop | - | "
                       + " | ".join(paper) + " | - |")
        for ln in r["lines"]:
            s = ln["settings"]
            seeds = f"{s['episodes']} (seeds {s['seed']}-{s['seed'] + s['episodes'] - 1})"
            if ln["status"] == "run":
                cells = _cells(ln["metrics"], columns, r["agent"])
                out.append(f"| {r['label']} | {_settings_text(s)} | {ln['machine']} | {seeds} | "
                           + " | ".join(cells) + f" | {_from(ln)} |")
            else:
                out.append(f"| {r['label']} | {_settings_text(s)} | - | {seeds} | "
                           + " | ".join([_not_run(ln)] + ["-"] * (len(columns) - 1)) + " | - |")
    return out


def _group_table(exp: Mapping[str, Any], columns: Sequence[str],
                 heads: Mapping[str, str]) -> list[str]:
    out = ["| object | engine, K, T | machine | " + " | ".join(heads[c] for c in columns) + " |",
           "|" + "---|" * (len(columns) + 3)]
    for g in exp["groups"]:
        paper = [g["paper"][c]["text"] if c in g["paper"] else "-" for c in columns]
        out.append(f"| {g['name']}: **paper** | IsaacGym | RTX 3070 Ti laptop | "
                   + " | ".join(paper) + " |")
        for ln in g["lines"]:
            if "metrics" in ln:
                cells = _cells(ln["metrics"], columns, "mppi")
                out.append(f"| {g['name']} | {_settings_text(ln['settings'])} | {ln['machine']} | "
                           + " | ".join(cells) + " |")
            else:
                out.append(f"| {g['name']} | {_settings_text(ln['settings'])} | - | not run "
                           f"({ln['rows_run']} of {ln['rows']} goals run) | "
                           + " | ".join(["-"] * (len(columns) - 1)) + " |")
    return out


def markdown(results: Mapping[str, Any], command: str) -> str:
    """RESULTS.md: per experiment the paper's numbers and ours side by side (see module doc)."""
    heads = dict(COLUMNS)
    lines = ["# The paper's tables, reproduced", "",
             f"Generated by `{command}` from the runs in `runs/` (one JSON per row and engine); "
             "do not edit. `mppi-gym reproduce --report` rewrites it from the runs there; "
             "`mppi-gym reproduce [--engine warp]` first makes the runs that are missing or "
             "stale (resumable: a run with the row's settings is kept), `--import PATH` takes a "
             "committed run whose settings are the row's. The paper's numbers are from "
             "`../shared/paper/EXPERIMENTS.md` (RTX 3070 Ti laptop, IsaacGym). Ours: mean ± std "
             "over the episodes that have the metric (n where fewer than all); time to goal is "
             "simulated seconds; solver / act time is the median wall-clock time of one `act` "
             "(a whole MPPI iteration), fabrics' own solve time for the fabrics rows.", ""]
    if results.get("quick"):
        lines += ["**A `--quick` smoke check** (2 episodes, K 16, 30-step episodes per row): "
                  "these numbers say that the rows run, not how well.", ""]
    for exp in results["experiments"]:
        used = {c for r in exp["rows"] for c in r["paper"]}
        used |= {c for r in exp["rows"] for c in r["row"].metrics}
        columns = [c for c, _ in COLUMNS if c in used or c in ("success", "time", "solver_ms")]
        lines += [f"## {exp['number']}. {exp['title']}", "", f"Paper: {exp['setup']}."]
        if exp["baselines"]:
            lines.append(f"Not reproduced: {exp['baselines']}.")
        lines.append("")
        if exp["groups"]:
            lines += [*_group_table(exp, columns, heads), "", "Per goal:", ""]
        lines += _table(exp, columns, heads)
        notes: dict[str, list[str]] = {}  # a note -> the rows it is for
        for r in exp["rows"]:
            if r["note"]:
                notes.setdefault(r["note"], []).append(r["label"])
        lines += ["", *(f"- {', '.join(labels)}: {note}" for note, labels in notes.items())
                  ] if notes else []
        if exp["refused"]:
            lines += ["", "Committed runs not imported (their settings are not the row's):", ""]
            lines += [f"- `{r['source']}`" + (f" run {r['index']}" if r["index"] is not None
                                              else "")
                      + (f" (@ {r['commit']})" if r.get("commit") else "")
                      + f" for {r['row']} on {r['engine']}: {'; '.join(r['problems'])}"
                      for r in exp["refused"]]
        lines.append("")
    return "\n".join(lines)
