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
