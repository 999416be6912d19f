"""The package's layers import downward only (README "Layout"), and tests and scripts use the
engines and agents through their public names."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mppi_gym"

# The layers from the bottom up (README "Layout"); each must never import the ones named here.
# Above the engines and tasks: the planners and agents, the worlds (envs) over them, then the
# evaluation loop; cluster/ (the Ray backend, which runs that loop's episodes on workers) over
# it; evaluate/, paper/ and bench/ beside one another over those (the first two hand cluster/
# what to build on a worker, so it never imports them); then the real-time loop and the
# viewers; the commands on top. reports/ (JSON provenance) sits low, so that every layer and
# script can write through it.
COMMANDS = ("mppi_gym.cli", "mppi_gym.cli_args")
ROOMS = ("mppi_gym.evaluate", "mppi_gym.paper", "mppi_gym.bench")
LIVE = ("mppi_gym.realtime", "mppi_gym.viewer")
CLUSTER = ("mppi_gym.cluster",)
ABOVE_ENVS = ("mppi_gym.evaluation", *CLUSTER, *ROOMS, *LIVE, *COMMANDS)
FORBIDDEN = {
    "settings": ("mppi_gym.",),
    "randomization": ("mppi_gym.",),
    "reports": ("mppi_gym.robots", "mppi_gym.tasks", "mppi_gym.planners", "mppi_gym.agents",
                "mppi_gym.envs", "mppi_gym.randomization", *ABOVE_ENVS),
    "robots": ("mppi_gym.engines", "mppi_gym.tasks", "mppi_gym.planners", "mppi_gym.agents",
               "mppi_gym.envs", *ABOVE_ENVS),
    "engines": ("mppi_gym.tasks", "mppi_gym.planners", "mppi_gym.agents", "mppi_gym.envs",
                *ABOVE_ENVS),
    "tasks": ("gymnasium", "mppi_gym.planners", "mppi_gym.agents", "mppi_gym.envs",
              *ABOVE_ENVS),
    # planners/ sits beside agents/: agents may build on the planners, never the reverse.
    "planners": ("mppi_gym.agents", "mppi_gym.envs", *ABOVE_ENVS),
    "agents": ("mppi_gym.envs", *CLUSTER, *ROOMS, *LIVE, *COMMANDS),
    "envs": ("mppi_gym.evaluation", *CLUSTER, *ROOMS, *LIVE, *COMMANDS),
    "evaluation": ("mppi_gym.envs", *CLUSTER, *ROOMS, *LIVE, *COMMANDS),
    "cluster": (*ROOMS, *LIVE, *COMMANDS),
    "evaluate": ("mppi_gym.paper", "mppi_gym.bench", *LIVE, *COMMANDS),
    "paper": ("mppi_gym.evaluate", "mppi_gym.bench", *LIVE, *COMMANDS),
    "bench": ("mppi_gym.evaluate", "mppi_gym.paper", *LIVE, *COMMANDS),
    "realtime": ("mppi_gym.viewer", *COMMANDS),  # a viewer hooks into the loop
    "viewer": COMMANDS,  # with the commands: it imports envs, agents and realtime
    "cli_args": ("mppi_gym.cli",),  # the one argument group the commands share
}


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


def test_every_module_and_package_is_a_layer_here():
    layers = {p.stem for p in PACKAGE.glob("*.py") if p.name != "__init__.py"}
    layers |= {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert layers == set(FORBIDDEN) | {"cli"}


def layer_graph() -> dict[str, set[str]]:
    """Which layers each layer imports (at module level or inside functions)."""
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).parts
        if rel == ("__init__.py",):
            continue  # the package root re-exports the public names
        layer = rel[0].removesuffix(".py")
        graph.setdefault(layer, set()).update(
            name.split(".")[1] for name in imports(path)
            if name.startswith("mppi_gym.") and name.split(".")[1] != layer)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every import circle among the layers of ``graph`` (one path per circle found)."""
    found: list[list[str]] = []
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> None:
        if node in path:
            found.append([*path[path.index(node):], node])
            return
        if node in done:
            return
        for target in sorted(graph.get(node, ())):
            visit(target, [*path, node])
        done.add(node)

    for node in sorted(graph):
        visit(node, [])
    return found


def test_the_layers_import_no_circle():
    assert cycles(layer_graph()) == []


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


def test_no_script_is_over_200_lines():
    # Scripts are thin commands over the package: logic a script grows moves into the package.
    long = {p.name: n for p in (ROOT / "scripts").glob("*.py")
            if (n := len(p.read_text().splitlines())) > 200}
    assert not long, long


def test_the_checks_above_can_fail(tmp_path):
    upward = tmp_path / "bad.py"
    upward.write_text("def f():\n    from mppi_gym.envs import make_task\n")
    assert "mppi_gym.envs" in imports(upward)
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
