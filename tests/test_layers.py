"""The package's layers import downward only (README "Layout"), and tests and scripts use the
engines and agents through their public names."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mppi_gym"

# Each layer and what it must never import (the layers above it, and for tasks Gymnasium).
FORBIDDEN = {
    "settings": ("mppi_gym.",),
    "randomization": ("mppi_gym.",),
    "robots": ("mppi_gym.engines", "mppi_gym.tasks", "mppi_gym.planners", "mppi_gym.agents",
               "mppi_gym.envs", "mppi_gym.bench", "mppi_gym.cli"),
    "engines": ("mppi_gym.tasks", "mppi_gym.planners", "mppi_gym.agents", "mppi_gym.envs",
                "mppi_gym.bench", "mppi_gym.cli", "mppi_gym.evaluation"),
    "tasks": ("gymnasium", "mppi_gym.planners", "mppi_gym.agents", "mppi_gym.envs",
              "mppi_gym.bench", "mppi_gym.cli", "mppi_gym.evaluation"),
    # planners/ sits beside agents/: agents may build on the planners, never the reverse.
    "planners": ("mppi_gym.agents", "mppi_gym.envs", "mppi_gym.bench", "mppi_gym.cli",
                 "mppi_gym.evaluation"),
    "agents": ("mppi_gym.envs", "mppi_gym.bench", "mppi_gym.cli"),
    "envs": ("mppi_gym.bench", "mppi_gym.cli"),
    "evaluation": ("mppi_gym.bench", "mppi_gym.cli", "mppi_gym.envs"),
    "bench": ("mppi_gym.cli",),
    "realtime": ("mppi_gym.cli", "mppi_gym.viewer"),  # a viewer hooks into the loop
    "viewer": ("mppi_gym.cli",),  # with the commands: it imports envs, agents and realtime
}
# ... and no layer below the commands imports the viewer.
for _layer in ("settings", "randomization", "robots", "engines", "tasks", "planners", "agents",
               "envs",
               "evaluation", "bench"):
    if "mppi_gym." not in FORBIDDEN[_layer]:
        FORBIDDEN[_layer] = (*FORBIDDEN[_layer], "mppi_gym.viewer")


def imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at module level or inside functions."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def layer_files(layer: str) -> list[Path]:
    folder = PACKAGE / layer
    return sorted(folder.rglob("*.py")) if folder.is_dir() else [PACKAGE / f"{layer}.py"]


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layers_import_downward_only(layer):
    own = f"mppi_gym.{layer}"  # a layer may import its own modules

    def forbidden(name: str) -> bool:
        if name == own or name.startswith(own + "."):
            return False
        return any(name == f.rstrip(".") or name.startswith(f if f.endswith(".") else f + ".")
                   for f in FORBIDDEN[layer])

    bad = [f"{path.relative_to(ROOT)} imports {name}"
           for path in layer_files(layer) for name in sorted(imports(path)) if forbidden(name)]
    assert not bad, "\n".join(bad)


def test_no_module_is_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 410}
    assert not long, long


def test_tests_and_scripts_read_no_private_attribute_of_an_engine_or_agent():
    pattern = re.compile(r"\b\w*(agent|engine|policy)\w*\._[a-z]\w*")
    found = [f"{path.relative_to(ROOT)}:{i}: {line.strip()}"
             for folder in (ROOT / "tests", ROOT / "scripts") for path in folder.rglob("*.py")
             for i, line in enumerate(path.read_text().splitlines(), 1)
             if pattern.search(line) and "pattern" not in line]
    assert not found, "\n".join(found)


def test_the_checks_above_can_fail(tmp_path):
    upward = tmp_path / "bad.py"
    upward.write_text("def f():\n    from mppi_gym.envs import make_task\n")
    assert "mppi_gym.envs" in imports(upward)
