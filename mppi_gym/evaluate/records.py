"""One episode as eval's report holds it, and a label as a file name: what the sequential
loop (commands.py) and the cluster's workers (distributed.py) both write."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mppi_gym.evaluate.plots import time_to_success

__all__ = ["episode_record", "safe_label"]


def episode_record(label: str, result: Any, dt: float, video: Path | None,
                   out: Path, effort: Sequence[float] = ()) -> dict[str, Any]:
    """One episode of the report: ``EpisodeResult.summary()`` (seed, steps, is_success,
    return, the last step's numeric info, act_ms_median) with the agent's label, act-time
    percentiles over all its acts, its first act's time on its own (``first_act_ms``: the
    first episode's holds the JIT compilation, which would otherwise pass for a p99), the
    time to success, the mean control effort over the steps
    (:func:`~mppi_gym.evaluate.trace.control_effort`; None without steps) and the video's
    path (relative to ``out``) or None."""
    times = 1e3 * np.asarray(result.act_times_s)
    p50, p95, p99 = (np.percentile(times, [50, 95, 99]) if times.size else [np.nan] * 3)
    tts = time_to_success(result, dt)
    return {"agent": label, **result.summary(), "act_ms_p50": float(p50),
            "act_ms_p95": float(p95), "act_ms_p99": float(p99),
            "first_act_ms": float(times[0]) if times.size else None,
            "time_to_success": None if np.isnan(tts) else tts,
            "control_effort": float(np.mean(effort)) if len(effort) else None,
            "video": str(video.relative_to(out)) if video is not None else None}


def safe_label(label: str) -> str:
    """``label`` as a file name (a video's)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label)
