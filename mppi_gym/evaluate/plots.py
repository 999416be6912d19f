"""The PNG plots of ``mppi-gym eval`` and ``compare``, one agent or several side by side.

- ``success.png``: success rate and the times to success of every agent;
- ``paths.png``: the scene from above (x-y) with the recorded paths (every ``framepos``
  sensor: the robot or its end effector, the object), one row per agent, one column per seed;
- ``costs.png``: every cost term over the first episode, one panel per agent;
- ``mppi.png``: eta, beta and the effective sample size over the first episode of each agent
  that records them (MPPI).

matplotlib is imported only when a plot is drawn, through its object API on the Agg canvas
(no pyplot, so no process-wide backend is chosen).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mppi_gym.evaluate.trace import EpisodeTrace

__all__ = ["AgentRun", "plot_all", "plot_costs", "plot_diagnostics", "plot_paths",
           "plot_success", "time_to_success"]

PATH_COLOURS = ("tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:cyan")
MAX_PATH_COLUMNS = 4


@dataclasses.dataclass
class AgentRun:
    """One agent's evaluation: its label, results (EpisodeResult) and traces, in seed order."""

    label: str
    results: list[Any]
    traces: list[EpisodeTrace]


def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def time_to_success(result: Any, dt: float) -> float:
    """Seconds to success of a successful episode (it ends there): its last ``time``, else
    steps x dt; NaN for a failure."""
    if not result.is_success:
        return math.nan
    return float(result.metrics.get("time", result.steps * dt))


def plot_success(runs: Sequence[AgentRun], path: Path) -> Path:
    """Success rate (bars, with k/n) and times to success (dots and a box) per agent."""
    fig = _figure(4.0 + 1.6 * len(runs), 3.6)
    rate_ax, time_ax = fig.subplots(1, 2)
    labels = [r.label for r in runs]
    x = np.arange(len(runs))
    rates = [np.mean([res.is_success for res in r.results]) if r.results else 0.0 for r in runs]
    bars = rate_ax.bar(x, rates, color="tab:green")
    for bar, run in zip(bars, runs, strict=True):
        k = sum(res.is_success for res in run.results)
        rate_ax.annotate(f"{k}/{len(run.results)}", (bar.get_x() + bar.get_width() / 2,
                                                      bar.get_height()), ha="center", va="bottom")
    rate_ax.set(xticks=x, ylim=(0, 1.12), ylabel="success rate", title="success")
    rate_ax.set_xticklabels(labels, rotation=20, ha="right")
    rng = np.random.default_rng(0)  # jitter of the dots only
    for i, run in enumerate(runs):
        dt = run.traces[0].dt if run.traces else 1.0
        times = [t for res in run.results if not math.isnan(t := time_to_success(res, dt))]
        if times:
            time_ax.boxplot([times], positions=[i], widths=0.5, showfliers=False)
            time_ax.scatter(i + rng.uniform(-0.15, 0.15, len(times)), times, s=12,
                            color="tab:green", zorder=3)
        else:
            time_ax.annotate("no successes", (i, 0.5), xycoords=("data", "axes fraction"),
                             ha="center", color="grey")
    time_ax.set(xticks=x, xlim=(-0.6, len(runs) - 0.4), ylabel="time to success [s]",
                title="time to success")
    time_ax.set_xticklabels(labels, rotation=20, ha="right")
    return _save(fig, path)


def _draw_scene(ax: Any, trace: EpisodeTrace) -> None:
    from matplotlib.patches import Circle, Polygon

    for fp in trace.scene:
        colour = "tab:red" if fp.role == "obstacle" else "0.75"
        alpha = 0.7 if fp.role == "obstacle" else 0.4
        if fp.kind == "circle":
            ax.add_patch(Circle(tuple(fp.xy), fp.radius, color=colour, alpha=alpha, lw=0))
        elif len(fp.xy) >= 3:
            ax.add_patch(Polygon(fp.xy, closed=True, color=colour, alpha=alpha, lw=0))
    if trace.goal is not None:
        ax.plot(*trace.goal[:2], marker="*", ms=14, color="tab:green", mec="k", mew=0.5,
                ls="none", label="goal", zorder=4)


def plot_paths(runs: Sequence[AgentRun], path: Path,
               max_columns: int = MAX_PATH_COLUMNS) -> Path:
    """The scene from above with each recorded path: rows agents, columns the first seeds."""
    cols = max(1, min(max_columns, max(len(r.traces) for r in runs)))
    fig = _figure(3.3 * cols, 3.3 * len(runs))
    axes = np.atleast_2d(fig.subplots(len(runs), cols, squeeze=False))
    for row, run in enumerate(runs):
        for col in range(cols):
            ax = axes[row, col]
            if col >= len(run.traces):
                ax.set_axis_off()
                continue
            trace, result = run.traces[col], run.results[col]
            _draw_scene(ax, trace)
            for i, name in enumerate(trace.positions):
                xy = trace.path(name)[:, :2]
                colour = PATH_COLOURS[i % len(PATH_COLOURS)]
                ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.5, label=name, zorder=3)
                ax.plot(*xy[0], marker="o", color=colour, ms=5, zorder=4)
                ax.plot(*xy[-1], marker="x", color=colour, ms=7, mew=2, zorder=4)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{run.label}, seed {trace.seed}: "
                         f"{'success' if result.is_success else 'failure'}", fontsize=9)
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            if row == 0 and col == 0:
                ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def plot_costs(runs: Sequence[AgentRun], path: Path) -> Path:
    """Every cost term (and their sum) over each agent's first episode."""
    fig = _figure(5.5 * len(runs), 3.4)
    axes = np.atleast_1d(fig.subplots(1, len(runs), squeeze=False)[0])
    for ax, run in zip(axes, runs, strict=True):
        if not run.traces or not run.traces[0].costs:
            ax.set_axis_off()
            continue
        trace = run.traces[0]
        total = None
        for name, values in trace.costs.items():
            v = np.asarray(values)
            t = trace.dt * np.arange(1, len(v) + 1)
            ax.plot(t, v, lw=1.2, label=name)
            total = v if total is None else total + v
        assert total is not None
        ax.plot(t, total, "k--", lw=1, label="total")
        ax.set(xlabel="time [s]", ylabel="cost per step",
               title=f"{run.label}, seed {trace.seed}: cost terms")
        ax.legend(fontsize=7)
    return _save(fig, path)


def plot_diagnostics(runs: Sequence[AgentRun], path: Path) -> Path | None:
    """eta, beta and ESS over the first episode of each agent that records them; None (and no
    file) when none does."""
    with_diag = [r for r in runs if r.traces and r.traces[0].diagnostics]
    if not with_diag:
        return None
    names = (("eta", "eta (sum of weights)"), ("beta", "beta (temperature)"),
             ("ess", "effective sample size"))
    fig = _figure(5.5 * len(with_diag), 6.5)
    axes = fig.subplots(len(names), len(with_diag), squeeze=False, sharex="col")
    for col, run in enumerate(with_diag):
        trace = run.traces[0]
        for row, (key, title) in enumerate(names):
            ax = axes[row, col]
            values = np.asarray(trace.diagnostics.get(key, []))
            ax.plot(trace.dt * np.arange(1, len(values) + 1), values, lw=1.2)
            ax.set_ylabel(title, fontsize=8)
            if row == 0:
                ax.set_title(f"{run.label}, seed {trace.seed}")
        axes[-1, col].set_xlabel("time [s]")
    return _save(fig, path)


def plot_all(runs: Sequence[AgentRun], folder: Path) -> list[Path]:
    """Every plot above into ``folder``; returns the files written."""
    # A run stopped mid-episode has a trace more than results: plot finished episodes only.
    runs = [AgentRun(r.label, r.results, r.traces[:len(r.results)]) for r in runs if r.results]
    if not runs:
        return []
    written = [plot_success(runs, folder / "success.png"), plot_paths(runs, folder / "paths.png"),
               plot_costs(runs, folder / "costs.png")]
    diag = plot_diagnostics(runs, folder / "mppi.png")
    return written + ([diag] if diag is not None else [])
