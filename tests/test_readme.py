"""The README's "Writing a task" example runs as written: a task outside the package, public
names only, registered with Gymnasium, solved by MPPI."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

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
