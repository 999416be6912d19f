"""The RL results tables: MPPI and the RL baselines, task by task, from the runs' own JSON.

:func:`write_rl_results` writes ``ROOT/RESULTS.md``, ``ROOT/results.json`` and the learning
curves (``scripts/rl_results.py`` is its command). It reads what the runs wrote and runs
nothing itself:

- ``ROOT/<task>/episodes.json``: ``mppi-gym compare ID --agents mppi,sb3:...,brax:...
  --episodes N --out ROOT/<task>`` (every agent on seeds 0..N-1 of the registered id through
  the one evaluation loop; success is the task's own whatever reward an agent was trained on).
  ``<task>`` is a folder of :data:`TASKS`: an id and its task options, e.g. ``omni_push_box_B``
  for OmniPushBox with ``--env-kwarg "start='B'"`` (the compare run and the training runs
  of a folder must have been made with its options);
- the training report of each RL agent there: ``report.json`` beside an SB3 ``model.zip``
  (``scripts/train_sb3.py``), ``<stem>.json`` beside a Brax ``.npz`` (``scripts/train_brax.py``);
- ``ROOT/runs/*/report.json``: every SB3 training attempt, kept whether it learned or not, for
  the attempts table and the learning curves (``ROOT/<task>/curves.png``).
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mppi_gym.agents.sb3_training import REWARD_KWARGS, CurvePoint, plot_curve
from mppi_gym.reports.report import mean_std

# folder under DIR -> (id, task options of its compare run and training runs)
TASKS: dict[str, tuple[str, dict[str, Any]]] = {
    "point_nav": ("mppi_gym/PointNav-v0", {}), "panda_reach": ("mppi_gym/PandaReach-v0", {}),
    "panda_push": ("mppi_gym/PandaPush-v0", {}),
    "omni_push_box": ("mppi_gym/OmniPushBox-v0", {}),
    "omni_push_box_B": ("mppi_gym/OmniPushBox-v0", {"start": "B"}),
    "omni_push_sphere": ("mppi_gym/OmniPushSphere-v0", {}),
    "diff_drive_push_box": ("mppi_gym/DiffDrivePushBox-v0", {}),
    "diff_drive_push_box_B": ("mppi_gym/DiffDrivePushBox-v0", {"start": "B"}),
    "mobile_pick_place": ("mppi_gym/MobilePickPlace-v0", {})}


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
    return reward_label(str(training.get("reward")), weights)


def reward_label(reward: str, weights: dict[str, Any] | None) -> str:
    """``shaped (potential γ 1, clearance 1 within 0.05 m)``: a reward option and its weights."""
    if not weights:
        return reward
    extra = (f", clearance {weights['clearance']:g} within {weights['clearance_margin']:g} m"
             if weights.get("clearance") else "")
    return f"{reward} (potential γ {weights['gamma']:g}{extra})"


def brax_training(doc: dict[str, Any]) -> dict[str, Any]:
    """What a ``scripts/train_brax.py`` report says of its training. Reports written before the
    reward option existed trained on ``-cost`` and did not record their step count, whose
    last learning-curve point is then taken."""
    steps = doc.get("train_steps") or doc["progress"][-1]["step"]
    return {"algo": "Brax PPO", "reward": reward_label(doc.get("reward", "cost"),
                                                      doc.get("reward_weights")),
            "features": doc.get("features"), "timesteps": steps, "resumed_steps": 0,
            "wall_s": doc["train_s"],
            "steps_per_s": doc.get("train_steps_per_s", steps / doc["train_s"]),
            "device": doc["machine"].get("gpu") or doc["machine"]["cpu"]}


def checkpoint(root: Path, agent: dict[str, Any]) -> Path:
    """An agent's checkpoint: the one of its run under ``root/runs`` where there is one (a
    compare run made in another checkout names that checkout's absolute path), else the path
    its compare run names."""
    path = Path(agent["settings"]["path"])
    here = root / "runs" / path.parent.name / path.name
    return here if path.parent.parent.name == "runs" and here.is_file() else path


def training_of(agent: dict[str, Any], root: Path) -> dict[str, Any]:
    """What an agent's training cost, from the report its run wrote (empty for MPPI)."""
    if agent["kind"] == "sb3":
        report = checkpoint(root, agent).parent / "report.json"
    elif agent["kind"] == "brax":
        report = checkpoint(root, agent).with_suffix(".json")
    else:
        return {}
    if not report.is_absolute():
        report = Path.cwd() / report
    if not report.exists():
        raise SystemExit(f"error: {agent['label']}: no training report at {report}; "
                         "results without their training budget are not reported")
    doc = json.loads(report.read_text())
    shown = str(report.relative_to(Path.cwd()) if report.is_relative_to(Path.cwd()) else report)
    if agent["kind"] == "brax":
        return {"report": shown, **brax_training(doc), "date": doc["date"],
                "command": doc["command"]}
    t = doc["training"]
    device = doc["machine"].get("gpu") or doc["machine"]["cpu"]
    return {"report": shown,
            "algo": t.get("algo", "PPO"), "reward": reward_text(t),
            "features": t.get("features"),
            "timesteps": t.get("trained_steps") or t.get("timesteps"),
            "resumed_steps": t.get("resumed_steps", 0),
            "wall_s": t.get("wall_s"), "steps_per_s": t.get("train_steps_per_s",
                                                              t.get("steps_per_s")),
            "device": device, "date": doc["date"], "command": doc["command"]}


def act_times(agent: dict[str, Any], eps: list[dict[str, Any]]) -> dict[str, Any]:
    """An agent's act time in ms: p50 and p99 over every act of its run but the first (the
    run's summary; each episode's p99 would let the first act's compilation pass for a p99),
    and that first act on its own, None where the run did not record it (before eval wrote
    ``first_act_ms``)."""
    steady = agent["summary"]["act_ms"]
    return {"act_ms_p50": steady["p50"], "act_ms_p99": steady["p99"],
            "first_act_ms": eps[0].get("first_act_ms") if eps else None}


def act_cell(row: dict[str, Any]) -> str:
    """``first act / p50 / p99`` of a table row, "not recorded" for a run without it."""
    first = row["first_act_ms"]
    first_text = "not recorded" if first is None else f"{first:.1f}"
    return f"{first_text} / {row['act_ms_p50']:.2f} / {row['act_ms_p99']:.2f}"


def agent_rows(doc: dict[str, Any], root: Path) -> list[dict[str, Any]]:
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
               **act_times(agent, eps),
               "training": training_of(agent, root)}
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


def brax_attempts(root: Path) -> dict[str, list[dict[str, Any]]]:
    """Every Brax PPO training run under ``root/runs`` (``*/brax_ppo_*.json``), by task: budget,
    device, the success on seeds 0-99 and the learning curve of Brax's own evaluations."""
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for report in sorted(root.glob("runs/*/brax_ppo_*.json")):
        doc = json.loads(report.read_text())
        config = doc["config"]
        curve = [{"steps": p["step"], "success_rate": p.get("eval/episode_success", math.nan),
                  "mean_return": p["eval/episode_reward"],
                  "std_return": p.get("eval/episode_reward_std", math.nan),
                  "wall_s": p.get("wall_s", math.nan)} for p in doc["progress"]]
        out[folder_of(doc["env_id"], doc.get("env_kwargs") or {})].append({
            "run": f"{report.parent.name}/{report.name}", **brax_training(doc),
            "num_envs": config["num_envs"], "layouts": doc.get("layouts"),
            "stopped_on_wall_budget": doc.get("stopped_on_wall_budget", False),
            "best_curve_success": max((p["success_rate"] for p in curve
                                       if not math.isnan(p["success_rate"])), default=None),
            "successes": doc["summary"]["successes"], "episodes": doc["summary"]["episodes"],
            "curve": curve, "command": doc["command"]})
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


def minutes(seconds: float) -> str:
    """Minutes, with a decimal under ten."""
    return f"{seconds / 60:.1f}" if seconds < 600 else f"{seconds / 60:.0f}"


def brax_lines(braxed: dict[str, list[dict[str, Any]]]) -> list[str]:
    """The table of every Brax PPO attempt."""
    lines = ["## Every Brax PPO training attempt", "",
             "Brax PPO on the task's MJX copy (`scripts/train_brax.py`). Success on seeds 0-99 "
             "of the Gymnasium world through the one evaluation loop; the best of Brax's own "
             "evaluations during training (its evaluation envs, the training layouts) beside it. "
             "Wall time is training's, JIT compilation included. Curves: "
             "`<task>/brax_curves.png`.", "",
             "| task | run | reward | features | envs | steps | wall [min] | steps/s | device "
             "| success | best during training |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for folder, runs in braxed.items():
        task = task_title(*TASKS[folder]).split("/")[1]
        for a in runs:
            stop = " (wall budget)" if a["stopped_on_wall_budget"] else ""
            best = ("-" if a["best_curve_success"] is None
                    else f"{100 * a['best_curve_success']:.0f} %")
            lines.append(f"| {task} | {a['run']} | {a['reward']} | {a['features'] or '-'} | "
                         f"{a['num_envs']} | {a['timesteps']:,}{stop} | {minutes(a['wall_s'])} "
                         f"| {a['steps_per_s']:,.0f} | {a['device']} | "
                         f"{a['successes']}/{a['episodes']} | {best} |")
    lines.append("")
    return lines


def markdown(tasks: dict[str, list[dict[str, Any]]], tried: dict[str, list[dict[str, Any]]],
             dates: dict[str, str], halted: Sequence[tuple[str, list[str]]] = (),
             braxed: dict[str, list[dict[str, Any]]] | None = None) -> str:
    lines = ["# MPPI against RL baselines on the same ids and seeds", "",
             "Written by `python scripts/rl_results.py benchmarks/rl` from the runs' own JSON "
             "(see its docstring); do not edit by hand. Every agent of a task ran the same "
             "episodes, seeds 0 to N - 1 (N in its success column), of the "
             "registered id (`reward=\"cost\"`: success and metrics are the task's own, whatever "
             "the reward an agent was trained on) through `mppi-gym compare`. Means ± std over "
             "episodes; time to success over the successful ones (n); control effort = "
             "mean((a / a_max)^2) per step, 0 idle and 1 at the limits; act time on the "
             "machine of the compare run: the run's first act (JIT compilation included; "
             "\"not recorded\" for runs made before eval kept it apart), then p50 and p99 "
             "over all the other acts of the run.", ""]
    for folder, rows in tasks.items():
        lines += [f"## {task_title(*TASKS[folder])}", "", f"Compare run: {dates[folder]}.", "",
                  "| agent | success | time to success [s] | final goal distance [m] (push: the "
                  "object's) | "
                  "contact steps | control effort | act [ms]: first (compilation) / p50 / "
                  "p99 of the rest | trained on | "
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
                rate = (f" ({t['steps_per_s']:,.0f} steps/s)" if r["kind"] == "brax" else "")
                compute = (f"{t['algo']}, {t['timesteps']:,} steps{resumed}, "
                           f"{minutes(t['wall_s'])} min{rate} on {t['device']}")
            else:
                trained, compute = "-", "-"
            lines.append(f"| {r['agent']} | {r['successes']}/{r['episodes']} | "
                         f"{r['time_to_success']} | {r['goal_distance']} | {r['contact_steps']} "
                         f"| {r['control_effort']} | {act_cell(r)} | {trained} | {compute} |")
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
    if braxed:
        lines += brax_lines(braxed)
    return "\n".join(lines)


def write_rl_results(root: Path) -> None:
    """Write ``root/RESULTS.md``, ``root/results.json`` and the learning-curve plots.

    Raises:
        SystemExit: a compare run that is incomplete or in the wrong folder, none at all, or an
            RL agent without its training report (``error: ...``).
    """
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
            tasks[folder] = agent_rows(doc, root)
            dates[folder] = f"{doc['date']}, {doc['machine']['cpu']}, `{doc['command']}`"
    if not tasks:
        raise SystemExit(f"error: no <task>/episodes.json under {root}; run mppi-gym compare")
    tried = attempts(root)
    for folder, runs in tried.items():
        plot_curve({a["run"]: curve_points(a["curve"]) for a in runs}, root / folder / "curves.png",
                   title=f"{task_title(*TASKS[folder])}: SB3 learning curves")
    braxed = brax_attempts(root)
    for folder, runs in braxed.items():
        plot_curve({a["run"]: curve_points(a["curve"]) for a in runs},
                   root / folder / "brax_curves.png",
                   title=f"{task_title(*TASKS[folder])}: Brax PPO learning curves",
                   success_label="success [%] (Brax's evaluation envs)")
    (root / "RESULTS.md").write_text(markdown(tasks, tried, dates, stopped(root), braxed))
    titled = {folder: task_title(*TASKS[folder]) for folder in TASKS}  # the id, start=...
    (root / "results.json").write_text(json.dumps({
        "tasks": {titled[k]: v for k, v in tasks.items()},
        "attempts": {titled[k]: [{kk: vv for kk, vv in a.items() if kk != "curve"} for a in v]
                     for k, v in tried.items()},
        "brax_attempts": {titled[k]: [{kk: vv for kk, vv in a.items() if kk != "curve"}
                                      for a in v] for k, v in braxed.items()}},
        indent=1) + "\n")
