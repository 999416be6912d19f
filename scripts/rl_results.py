#!/usr/bin/env python
"""benchmarks/rl/RESULTS.md and results.json: MPPI and the RL baselines, task by task.

    python scripts/rl_results.py benchmarks/rl

Reads what the runs wrote and runs nothing itself:

- ``DIR/<task>/episodes.json``: ``mppi-gym compare ID --agents mppi,sb3:...,brax:...
  --episodes N --out DIR/<task>`` (every agent on seeds 0..N-1 of the registered id through
  the one evaluation loop; success is the task's own whatever reward an agent was trained on).
  ``<task>`` is a folder of :data:`TASKS`: an id and its task options, e.g. ``omni_push_box_B``
  for OmniPushBox with ``--env-kwarg "start='B'"`` (the compare run and the training runs
  of a folder must have been made with its options);
- the training report of each RL agent there: ``report.json`` beside an SB3 ``model.zip``
  (``scripts/train_sb3.py``), ``<stem>.json`` beside a Brax ``.npz`` (``scripts/train_brax.py``);
- ``DIR/runs/*/report.json``: every SB3 training attempt, kept whether it learned or not, for
  the attempts table and the learning curves (``DIR/<task>/curves.png``).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mppi_gym.agents.sb3_training import REWARD_KWARGS, CurvePoint, plot_curve
from mppi_gym.bench.report import mean_std

# folder under DIR -> (id, task options of its compare run and training runs)
TASKS: dict[str, tuple[str, dict[str, Any]]] = {
    "point_nav": ("mppi_gym/PointNav-v0", {}), "panda_reach": ("mppi_gym/PandaReach-v0", {}),
    "panda_push": ("mppi_gym/PandaPush-v0", {}),
    "omni_push_box": ("mppi_gym/OmniPushBox-v0", {}),
    "omni_push_box_B": ("mppi_gym/OmniPushBox-v0", {"start": "B"}),
    "omni_push_sphere": ("mppi_gym/OmniPushSphere-v0", {}),
    "diff_drive_push_box": ("mppi_gym/DiffDrivePushBox-v0", {}),
    "diff_drive_push_box_B": ("mppi_gym/DiffDrivePushBox-v0", {"start": "B"})}


def task_title(env_id: str, options: dict[str, Any]) -> str:
    """``mppi_gym/OmniPushBox-v0, start='B'``: the id and its task options."""
    return ", ".join([env_id, *(f"{k}={v!r}" for k, v in sorted(options.items()))])


def folder_of(env_id: str, env_kwargs: dict[str, Any]) -> str:
    """The folder of TASKS for a run of ``env_id`` made with ``env_kwargs`` (reward options
    aside); a SystemExit naming the id and options where TASKS has none."""
    options = {k: v for k, v in env_kwargs.items() if k not in REWARD_KWARGS}
    for folder, (tid, topts) in TASKS.items():
        if tid == env_id and topts == options:
            return folder
    raise SystemExit(f"error: no folder in TASKS for {task_title(env_id, options)}: add one")


def stat(values: list[Any], digits: int = 2) -> str:
    """mean ± std of the finite values ("-" for none), with n where some are missing."""
    return mean_std(values, digits)


def reward_text(training: dict[str, Any]) -> str:
    """The training reward, with the shaped reward's potential discount (and its clearance
    term where one was on)."""
    weights = (training.get("env_kwargs") or {}).get("reward_weights")
    reward = str(training.get("reward"))
    if not weights:
        return reward
    extra = (f", clearance {weights['clearance']:g} within {weights['clearance_margin']:g} m"
             if weights.get("clearance") else "")
    return f"{reward} (potential γ {weights['gamma']:g}{extra})"


def training_of(agent: dict[str, Any]) -> dict[str, Any]:
    """What an agent's training cost, from the report its run wrote (empty for MPPI)."""
    settings = agent["settings"]
    if agent["kind"] == "sb3":
        report = Path(settings["path"]).parent / "report.json"
    elif agent["kind"] == "brax":
        report = Path(settings["path"]).with_suffix(".json")
    else:
        return {}
    if not report.is_absolute():
        report = Path.cwd() / report
    if not report.exists():
        raise SystemExit(f"error: {agent['label']}: no training report at {report}; "
                         "results without their training budget are not reported")
    doc = json.loads(report.read_text())
    t = doc["training"]
    device = doc["machine"].get("gpu") or doc["machine"]["cpu"]
    return {"report": str(report.relative_to(Path.cwd()) if report.is_relative_to(Path.cwd())
                          else report),
            "algo": t.get("algo", "PPO"), "reward": reward_text(t),
            "features": t.get("features"),
            "timesteps": t.get("trained_steps") or t.get("timesteps"),
            "resumed_steps": t.get("resumed_steps", 0),
            "wall_s": t.get("wall_s"), "steps_per_s": t.get("train_steps_per_s",
                                                              t.get("steps_per_s")),
            "device": device, "date": doc["date"], "command": doc["command"]}


def agent_rows(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per agent of a compare report: its metrics over the episodes and its budget."""
    by_agent: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for e in doc["episodes"]:
        by_agent[e["agent"]].append(e)
    rows = []
    for agent in doc["agents"]:
        eps = by_agent[agent["label"]]
        name = agent["label"]
        if agent["kind"] in ("sb3", "brax"):  # its run's folder says which run it is
            path = Path(agent["settings"]["path"])
            name = f"{agent['kind']}: {path.parent.name}/{path.name}"
        row = {"agent": name, "kind": agent["kind"], "spec": agent["spec"],
               "episodes": len(eps), "successes": sum(bool(e["is_success"]) for e in eps),
               "time_to_success": stat([e["time_to_success"] for e in eps]),
               # a push's: the object's position error
               "goal_distance": stat([e.get("goal_distance", e.get("position_error"))
                                      for e in eps], 3),
               "contact_steps": stat([e.get("contact_count") for e in eps], 1),
               "control_effort": stat([e.get("control_effort") for e in eps], 3),
               "act_ms_p50": statistics.median(e["act_ms_p50"] for e in eps),
               "act_ms_p99": max(e["act_ms_p99"] for e in eps),
               "training": training_of(agent)}
        if agent["kind"] == "mppi":
            config = agent["settings"]["config"]
            row["per_step"] = (f"K {config['num_samples']} × T {config['horizon']} rollouts "
                               f"({agent['settings']['engine']})")
        rows.append(row)
    return rows


def attempts(root: Path) -> dict[str, list[dict[str, Any]]]:
    """Every SB3 training run under ``root/runs``, by task: settings, budget, final result."""
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for report in sorted(root.glob("runs/*/report.json")):
        doc = json.loads(report.read_text())
        t = doc["training"]
        hp = t["hyperparameters"]
        out[folder_of(doc["env_id"], t.get("env_kwargs") or {})].append({
            "run": report.parent.name + (f" (resumed at {t['resumed_steps']:,} steps)"
                                         if t.get("resumed_from") else ""),
            "algo": t["algo"], "entry": t["entry"],
            "reward": reward_text(t), "features": t.get("features"),
            "n_envs": t.get("n_envs", 1), "gradient_steps": hp.get("gradient_steps", 1),
            "timesteps": t.get("trained_steps") or t["timesteps"], "wall_s": t["wall_s"],
            "best_steps": t["best_steps"], "curve": t["curve"],
            "successes": doc["summary"]["successes"], "episodes": doc["summary"]["episodes"],
            "last_successes": doc["last_checkpoint"]["summary"]["successes"],
            "cpu": doc["machine"]["cpu"], "command": doc["command"]})
    return out


def stopped(root: Path) -> list[tuple[str, list[str]]]:
    """The stopped attempts under ``root/stopped``: each log's name and one line of it (why and
    where it was stopped, from the ``#`` header under the command, and its last curve point)."""
    out = []
    for log in sorted(root.glob("stopped/*.log")):
        lines = log.read_text().splitlines()
        head = [line[1:].strip() for line in lines[:5] if line.startswith("#")]
        points = [" ".join(line.split()) for line in lines
                  if " steps " in line and "success" in line]
        note = " ".join(head[1:]) if len(head) > 1 else "its command is in benchmarks/NOTES.md"
        out.append((log.name, [note + (f"; last curve point: {points[-1]}" if points else "")]))
    return out


def curve_points(curve: list[dict[str, Any]]) -> list[CurvePoint]:
    fields = CurvePoint.__dataclass_fields__
    return [CurvePoint(**{k: p.get(k, math.nan) for k in fields}) for p in curve]


def markdown(tasks: dict[str, list[dict[str, Any]]], tried: dict[str, list[dict[str, Any]]],
             dates: dict[str, str], halted: Sequence[tuple[str, list[str]]] = ()) -> str:
    lines = ["# MPPI against RL baselines on the same ids and seeds", "",
             "Written by `python scripts/rl_results.py benchmarks/rl` from the runs' own JSON "
             "(see its docstring); do not edit by hand. Every agent of a task ran the same "
             "episodes, seeds 0 to N - 1 (N in its success column), of the "
             "registered id (`reward=\"cost\"`: success and metrics are the task's own, whatever "
             "the reward an agent was trained on) through `mppi-gym compare`. Means ± std over "
             "episodes; time to success over the successful ones (n); control effort = "
             "mean((a / a_max)^2) per step, 0 idle and 1 at the limits; act time on the "
             "machine of the compare run.", ""]
    for folder, rows in tasks.items():
        lines += [f"## {task_title(*TASKS[folder])}", "", f"Compare run: {dates[folder]}.", "",
                  "| agent | success | time to success [s] | final goal distance [m] (push: the "
                  "object's) | "
                  "contact steps | control effort | act p50 / p99 [ms] | trained on | "
                  "compute |", "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            t = r["training"]
            if r["kind"] == "mppi":
                trained, compute = "-", f"no training; {r['per_step']} per step"
            elif t:
                trained = f"reward {t['reward']}" + (f", features {t['features']}"
                                                     if t["features"] else "")
                resumed = (f" (resumed at {t['resumed_steps']:,}; the wall time is after it)"
                           if t.get("resumed_steps") else "")
                compute = (f"{t['algo']}, {t['timesteps']:,} steps{resumed}, "
                           f"{t['wall_s'] / 60:.0f} min on {t['device']}")
            else:
                trained, compute = "-", "-"
            lines.append(f"| {r['agent']} | {r['successes']}/{r['episodes']} | "
                         f"{r['time_to_success']} | {r['goal_distance']} | {r['contact_steps']} "
                         f"| {r['control_effort']} | {r['act_ms_p50']:.2f} / "
                         f"{r['act_ms_p99']:.2f} | {trained} | {compute} |")
        lines.append("")
    lines += ["## Every SB3 training attempt", "",
              "Success of the best learning-curve checkpoint (`model`) and of the last weights "
              "(`last`) on seeds 0-99; the curve's episodes are seeds 10 000+. Curves: "
              "`<task>/curves.png`.", "",
              "| task | run | algorithm (rl-zoo3 entry) | reward | features | envs × "
              "gradient steps | steps | wall [min] | best at | model | last |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for folder, runs in tried.items():
        for a in runs:
            task = task_title(*TASKS[folder]).split("/")[1]
            lines.append(f"| {task} | {a['run']} | {a['algo']} ({a['entry']}) | "
                         f"{a['reward']} | {a['features'] or '-'} | {a['n_envs']} × "
                         f"{a['gradient_steps']} | {a['timesteps']:,} | {a['wall_s'] / 60:.0f} "
                         f"| {a['best_steps']:,} | {a['successes']}/{a['episodes']} | "
                         f"{a['last_successes']}/{a['episodes']} |")
    lines.append("")
    if halted:
        lines += ["Stopped before their end (no evaluation on seeds 0-99; each log holds its "
                  "command and learning curve, `stopped/<log>`):", ""]
        lines += [f"- `{name}`: {' '.join(text)}" for name, text in halted]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", type=Path)
    args = p.parse_args(argv)
    root: Path = args.root
    tasks: dict[str, list[dict[str, Any]]] = {}
    dates: dict[str, str] = {}
    for folder, (env_id, options) in TASKS.items():
        report = root / folder / "episodes.json"
        if report.exists():
            doc = json.loads(report.read_text())
            if not doc["complete"]:
                raise SystemExit(f"error: {report} is not complete ({doc['stopped']})")
            if (doc["env_id"], doc.get("env_kwargs") or {}) != (env_id, options):
                raise SystemExit(f"error: {report} is a run of "
                                 f"{task_title(doc['env_id'], doc.get('env_kwargs') or {})}, "
                                 f"but {folder} is {task_title(env_id, options)}")
            tasks[folder] = agent_rows(doc)
            dates[folder] = f"{doc['date']}, {doc['machine']['cpu']}, `{doc['command']}`"
    if not tasks:
        raise SystemExit(f"error: no <task>/episodes.json under {root}; run mppi-gym compare")
    tried = attempts(root)
    for folder, runs in tried.items():
        plot_curve({a["run"]: curve_points(a["curve"]) for a in runs}, root / folder / "curves.png",
                   title=f"{task_title(*TASKS[folder])}: SB3 learning curves")
    (root / "RESULTS.md").write_text(markdown(tasks, tried, dates, stopped(root)))
    titled = {folder: task_title(*TASKS[folder]) for folder in TASKS}  # the id, start=...
    (root / "results.json").write_text(json.dumps({
        "tasks": {titled[k]: v for k, v in tasks.items()},
        "attempts": {titled[k]: [{kk: vv for kk, vv in a.items() if kk != "curve"} for a in v]
                     for k, v in tried.items()}}, indent=1) + "\n")
    print(f"wrote {root / 'RESULTS.md'} and results.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
