"""One-line progress per row and the closing table of ``mppi-gym bench``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def _name(row: Mapping[str, Any]) -> str:
    return str(row.get("variant", row.get("engine", "?")))


def rollout_line(row: Mapping[str, Any]) -> str:
    """``push[elliptic] warp K=1024 median 15.07 ms (0.942 ms/step) ... check ok (...)``."""
    head = f"{row['scene']:<16} {_name(row):<12} K={row['K']:<5}"
    if "error" in row:
        return f"{head} ERROR {row['error'][:160]}"
    check = row.get("check")
    verdict = "" if check is None else (
        f"  check {'ok' if check['passed'] else 'FAILED'} "
        f"(qpos err max {check['first']['qpos_max_err']:.1e}, "
        f"{100 * check['first']['worlds_within_tol']:.0f}% worlds in tol)")
    return (f"{head} median {row['median_ms']:8.2f} ms  ({row['ms_per_physics_step']:.3f} "
            f"ms/step)  first call {row['first_call_s']:.1f} s{verdict}")


def agent_line(row: Mapping[str, Any]) -> str:
    """``agent mppi_gym/PandaPush-v0 warp K=1024 act 9.32 ms (107 Hz) rollout ...``."""
    head = f"agent {row.get('env_id', '?'):<24} {_name(row):<12} K={row.get('K', '?')!s:<5}"
    if "error" in row:
        return f"{head} ERROR {row['error'][:160]}"
    return (f"{head} act {row['act_median_ms']:8.2f} ms ({row['act_hz']:.0f} Hz)  rollout "
            f"{row['rollout_median_ms']:8.2f} ms  ratio {row['act_over_rollout']:.2f}")


def summary(doc: Mapping[str, Any]) -> str:
    """Median ms per batch, one table per scene (K down, variants across); then the errors
    and failed checks."""
    lines = ["", "median ms per batch (bare rollout):"]
    rows = [r for r in doc.get("rollout", []) if "error" not in r]
    names = list(dict.fromkeys(_name(r) for r in rows))
    for scene in dict.fromkeys(r["scene"] for r in rows):
        lines.append(f"  {scene}: " + " | ".join(["K", *names]))
        for k in sorted({r["K"] for r in rows if r["scene"] == scene}):
            cells = []
            for name in names:
                match = [r for r in rows
                         if r["scene"] == scene and r["K"] == k and _name(r) == name]
                cells.append(f"{match[0]['median_ms']:.2f}" if match else "-")
            lines.append(f"    {k} | " + " | ".join(cells))
    for r in doc.get("rollout", []):
        where = f"{r.get('scene')} {_name(r)} K={r.get('K')}"
        if "error" in r:
            lines.append(f"  error: {where}: {r['error'][:200]}")
        elif r.get("check") is not None and not r["check"]["passed"]:
            lines.append(f"  check FAILED: {where}: " + "; ".join(r["check"]["failures"]))
    for r in doc.get("agent", []):
        if "error" in r:
            lines.append(f"  agent error: {r.get('env_id')} {_name(r)} K={r.get('K')}: "
                         f"{r['error'][:200]}")
    return "\n".join(lines)
