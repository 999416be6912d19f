"""The docs say what the code does: the README's "Writing a task" example runs as written (a
task outside the package, public names only, registered with Gymnasium, solved by MPPI), and
each task module's observation sizes are its task's."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import mppi_gym
from mppi_gym.envs import TASKS

README = Path(__file__).resolve().parents[1] / "README.md"
MARKER = "<!-- the Writing-a-task example: tests/test_readme.py executes this block -->"


def example_code() -> str:
    text = README.read_text()
    assert MARKER in text, "the README lost its example marker"
    match = re.search(r"```python\n(.*?)```", text[text.index(MARKER):], re.DOTALL)
    assert match is not None
    return match.group(1)


def test_the_example_uses_public_names_only():
    code = example_code()
    imports = re.findall(r"^(?:from|import) (\S+)", code, re.MULTILINE)
    assert all(not part.startswith("_") for name in imports for part in name.split("."))
    assert "mppi_gym/envs" not in code and "._" not in code.replace("__main__", "")


def test_the_example_registers_a_task_and_mppi_solves_it(tmp_path):
    script = tmp_path / "planar_arm.py"
    script.write_text(example_code())
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = [line for line in out.stdout.splitlines() if line.startswith("seed ")]
    assert len(lines) == 3 and all("success True" in line for line in lines), out.stdout


def test_the_rl_figures_are_those_of_the_results_tables():
    # The README's SAC paragraph quotes benchmarks/rl/results.json (scripts/rl_results.py):
    # each figure is rebuilt here from it, so a regenerated table that moves one fails here.
    import json

    results = json.loads((README.parent / "benchmarks" / "rl" / "results.json").read_text())

    def row(task: str, agent: str) -> dict:
        (found,) = [r for r in results["tasks"][task] if r["agent"] == agent]
        return found

    def score(r: dict) -> str:
        return f"{r['successes']}/{r['episodes']}"

    nav, reach = "mppi_gym/PointNav-v0", "mppi_gym/PandaReach-v0"
    push = "mppi_gym/PandaPush-v0"
    sac_nav = [row(nav, f"sb3: sac_point_nav_s{i}/model.zip") for i in (0, 1)]
    sac_reach = [row(reach, f"sb3: sac_panda_reach_links_clearance_s{i}/model.zip")
                 for i in (0, 1)]
    sac_push = row(push, "sb3: sac_panda_push_s0/model.zip")
    mppi_push = row(push, "mppi")
    walls = [round(r["training"]["wall_s"] / 60) for r in sac_nav + sac_reach]
    # The same seeds: PandaPush's compare run has seeds 0 to N - 1 for both agents.
    assert sac_push["episodes"] == mppi_push["episodes"]
    (attempt,) = [a for a in results["attempts"][push] if a["run"] == "sac_panda_push_s0"]
    text = " ".join(README.read_text().split())
    for figure in [
        f"({min(walls)}-{max(walls)} min a run on PointNav and PandaReach)",
        f"SAC reaches {score(sac_nav[0])} and {score(sac_nav[1])} on PointNav",
        f"{score(sac_reach[0])} and {score(sac_reach[1])} on PandaReach",
        f"against MPPI's {score(row(nav, 'mppi'))} and {score(row(reach, 'mppi'))} with no "
        "training",
        f"on PandaPush it reaches {score(sac_push)} on seeds 0-{sac_push['episodes'] - 1}, "
        f"where MPPI reaches {score(mppi_push)} "
        f"({attempt['successes']}/{attempt['episodes']} on seeds 0-99)",
        f"**{score(sac_reach[0])}, {score(sac_reach[1])}** (best curve checkpoints, in the "
        "compare run",
        f"| {score(sac_push)} on seeds 0-{sac_push['episodes'] - 1} (MPPI {score(mppi_push)} "
        f"on the same seeds); {attempt['successes']}/{attempt['episodes']} on seeds 0-99 |",
    ]:
        assert figure in text, figure


@pytest.mark.parametrize("env_id", [s.id for s in TASKS])
def test_each_task_module_states_its_observation_sizes(env_id):
    """``Observation (N,): qpos (nq...), qvel (nv...), goal (goal_dim...)[, scene
    (scene_dim...)]`` in the task module's docstring, every number the task's own."""
    task = mppi_gym.make_task(env_id)
    doc = " ".join((sys.modules[type(task).__module__].__doc__ or "").split())
    match = re.search(r"Observation \((\d+),\)", doc)
    assert match, f"{type(task).__module__}'s docstring states no 'Observation (N,)'"
    line = doc[match.start():]
    stated = {part: int(n) for part, n in re.findall(r"\b(qpos|qvel|goal|scene) \((\d+)\b",
                                                     line[:line.find(".", 20)])}
    actual = {"qpos": task.nq, "qvel": task.nv, "goal": task.goal_dim}
    if task.scene_dim:
        actual["scene"] = task.scene_dim
    assert (int(match.group(1)), stated) == (task.obs_dim, actual)


def layout_block() -> str:
    text = README.read_text()
    section = text[text.index("## Layout"):]
    match = re.search(r"```\n(.*?)```", section, re.DOTALL)
    assert match is not None, "the README's Layout section lost its block"
    return match.group(1)


def named_in_layout(block: str) -> set[str]:
    """The top-level modules and packages of mppi_gym the Layout block names (mppi_gym/X.py or
    mppi_gym/X/)."""
    return {m.group(1) for m in re.finditer(r"\bmppi_gym/(\w+)(?:\.py\b|/)", block)}


def test_the_layout_names_every_module_and_package_and_no_other():
    package = README.parent / "mppi_gym"
    present = {p.stem for p in package.glob("*.py") if p.name != "__init__.py"}
    present |= {p.name for p in package.iterdir()
                if p.is_dir() and not p.name.startswith((".", "__"))}
    named = named_in_layout(layout_block())
    assert not present - named, f"the README's Layout block misses {sorted(present - named)}"
    assert not named - present, f"the README's Layout block names {sorted(named - present)}, " \
                                "which mppi_gym does not have"


def test_the_layout_check_can_fail():
    assert named_in_layout("mppi_gym/cli.py  x\nmppi_gym/bench/  y, mppi_gym/gone.py") == {
        "cli", "bench", "gone"}
