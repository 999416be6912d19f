"""A planner defined outside the package, named on a command line as ``MODULE:CLASS``.

    my_planners.best_few:BestFew     a class of an importable module (on ``sys.path``,
                                     e.g. through ``PYTHONPATH``)
    path/to/best_few.py:BestFew      a class of a Python file, loaded from its path

Either form must name a :class:`~mppi_gym.planners.base.SamplingPlanner` subclass that
defines its update rule (``init_state`` and ``update``) and its ``Settings`` (a settings
dataclass that builds with no arguments); anything else is refused with a ValueError that
names the value and what to write. This is what lets "adding a planner is one file" hold on
the command line too: ``mppi-gym eval ID --agent my_planners.best_few:BestFew``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path

from mppi_gym.planners.base import SamplingPlanner

__all__ = ["FORMS", "import_planner", "is_planner_reference"]

FORMS = "MODULE:CLASS (an importable module, e.g. my_planners:BestFew) or FILE.py:CLASS"


def _split(text: str) -> tuple[str, str] | None:
    """(module or file, class name) of ``MODULE:CLASS`` / ``FILE.py:CLASS``, else None. The
    class is after the last colon (a file path may hold one) and has no dots: one attribute
    of the module, so that a reference cannot reach into another object."""
    where, sep, name = text.strip().rpartition(":")
    if not sep or not where or not name.isidentifier():
        return None
    if not (where.endswith(".py") or all(p.isidentifier() for p in where.split("."))):
        return None
    return where, name


def is_planner_reference(text: str) -> bool:
    """Whether ``text`` has the shape of ``MODULE:CLASS`` or ``FILE.py:CLASS`` (it may still
    fail to import); the registered names (``mppi``, ``cem``, ...) do not."""
    return _split(text) is not None


def _module_from_file(text: str, path: Path) -> object:
    """The module of a Python file, registered in ``sys.modules`` before it runs (dataclasses
    and the settings' type hints look their module up there) under a name unique to the
    file's resolved path, so that two files of the same name do not replace each other."""
    resolved = path.resolve()
    name = f"mppi_gym_external_{resolved.stem}_" + hashlib.sha1(
        str(resolved).encode()).hexdigest()[:10]
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, resolved)
    if spec is None or spec.loader is None:
        raise ValueError(f"planner {text!r}: cannot load {path} as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    return module


def import_planner(text: str) -> type[SamplingPlanner]:
    """The planner class ``text`` (``MODULE:CLASS`` or ``FILE.py:CLASS``) names.

    Raises:
        ValueError: ``text`` is not of either form, its module or file cannot be found, it
            has no such attribute, or the attribute is not a complete SamplingPlanner
            subclass (the message says which, and what to write). An error raised while the
            module itself runs is raised on as it is, with its traceback.
    """
    text = text.strip()
    parts = _split(text)
    if parts is None:
        raise ValueError(f"planner {text!r} is not a registered name nor {FORMS}")
    where, name = parts
    if where.endswith(".py"):
        path = Path(where).expanduser()
        if not path.is_file():
            raise ValueError(f"planner {text!r}: file {where} does not exist")
        module = _module_from_file(text, path)
    else:
        try:
            module = importlib.import_module(where)
        except ModuleNotFoundError as err:
            if err.name is None or not (where == err.name or where.startswith(err.name + ".")):
                raise  # a module that the planner's module imports is missing: its own error
            raise ValueError(
                f"planner {text!r}: no module named {err.name!r} on sys.path; put its folder "
                f"on PYTHONPATH, or name the file: path/to/{where.split('.')[-1]}.py:{name}"
            ) from None
    cls = getattr(module, name, None)
    if cls is None:
        raise ValueError(f"planner {text!r}: {where} defines no {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, SamplingPlanner)):
        raise ValueError(f"planner {text!r}: {name} is not a SamplingPlanner subclass (it is "
                         f"{cls!r}); a planner is `class {name}(mppi_gym.planners."
                         "SamplingPlanner)` with its Settings, init_state and update")
    missing = [m for m in ("init_state", "update")
               if getattr(cls, m) is getattr(SamplingPlanner, m)]
    if missing:
        raise ValueError(f"planner {text!r}: {name} defines no {' and no '.join(missing)}: "
                         "a planner is its update rule (see mppi_gym.planners.base)")
    settings = getattr(cls, "Settings", None)
    if not (isinstance(settings, type) and dataclasses.is_dataclass(settings)):
        raise ValueError(f"planner {text!r}: {name}.Settings must be a settings class "
                         "(`@mppi_gym.settings.settings`, a frozen dataclass), got "
                         f"{settings!r}")
    try:
        settings()
    except (TypeError, ValueError) as err:
        raise ValueError(f"planner {text!r}: {name}.Settings() must build with its defaults "
                         f"alone: {err}") from None
    return cls
