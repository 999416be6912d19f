"""A missing optional package is a ModuleNotFoundError that names the extra to install.

The error type matters beyond the message: ``pytest.importorskip`` (and any ``except
ModuleNotFoundError`` in a user's script) treats only a ModuleNotFoundError as "not installed",
so an adapter that re-raised a plain ImportError made a ``.[dev]``-only test run fail instead of
skip. Each case hides the package (``sys.modules[name] = None`` makes importing it raise
ModuleNotFoundError) whether or not it is installed here.
"""

from __future__ import annotations

import importlib
import sys

import pytest


def _import(module: str):
    def load():
        return importlib.import_module(module)
    return load


def _call(module: str, function: str, *args):
    def load():
        return getattr(importlib.import_module(module), function)(*args)
    return load


# (hidden package, what imports it, the advice the message must carry)
CASES = {
    "brax": ("brax", _import("mppi_gym.agents.brax_env"), r"mppi_gym\[brax\]"),
    "sb3": ("stable_baselines3", _call("mppi_gym.agents.baselines", "_sb3"),
            r"mppi_gym\[rl\]"),
    "sb3_contrib": ("sb3_contrib", _call("mppi_gym.agents.baselines", "_contrib"),
                    r"mppi_gym\[rl\]"),
    "warp": ("mujoco_warp", _import("mppi_gym.engines.warp"), r"mppi_gym\[gpu\]"),
    "engine": ("mujoco_warp", _call("mppi_gym.engines", "engine_class", "warp"),
               r"mppi_gym\[gpu\]"),
    "viser": ("viser", _call("mppi_gym.viewer.web", "require_viser"), r"\.\[viewer\]"),
    "zmq": ("zmq", _call("mppi_gym.realtime.server", "require_zmq"), r"\.\[realtime\]"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_missing_extra_is_a_module_not_found_error_naming_it(case, monkeypatch):
    package, load, advice = CASES[case]
    monkeypatch.setitem(sys.modules, package, None)
    # Its submodules too, which an earlier test may have imported (import finds them first).
    for cached in [m for m in sys.modules if m.startswith(package + ".")]:
        monkeypatch.delitem(sys.modules, cached)
    # The adapters import their package when they are imported: they are imported afresh
    # (and put back as they were afterwards).
    for cached in [m for m in sys.modules
                   if m.startswith(("mppi_gym.agents.brax_env", "mppi_gym.engines.warp"))]:
        monkeypatch.delitem(sys.modules, cached)
    with pytest.raises(ModuleNotFoundError, match=advice) as raised:
        load()
    assert raised.value.name.split(".")[0] == package  # e.g. brax.envs: the package is missing
