"""The checking behind every settings class: the :func:`settings` decorator (unknown names,
types, Literal values) and :func:`replace_from_strings` (``KEY=VALUE`` into typed fields)."""

from __future__ import annotations

import ast
import dataclasses
import functools
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal, TypeVar, Union, dataclass_transform, get_args, get_origin

import numpy as np

T = TypeVar("T")



def _describe(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def _matches(value: Any, hint: Any) -> bool:
    """Whether ``value`` is of the annotated type ``hint`` (the few kinds settings use)."""
    origin = get_origin(hint)
    if hint is Any:
        return True
    if hint is type(None):
        return value is None
    if origin in (Union, types.UnionType):
        return any(_matches(value, h) for h in get_args(hint))
    if origin is Literal:
        return value in get_args(hint)
    if hint is bool:
        return isinstance(value, bool | np.bool_)
    if hint is int:
        return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
    if hint is float:
        return (isinstance(value, int | float | np.integer | np.floating)
                and not isinstance(value, bool | np.bool_))
    if hint is str:
        return isinstance(value, str)
    if origin is tuple:
        args = get_args(hint)
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_matches(v, args[0]) for v in value)
        return len(args) == len(value) and all(_matches(v, h) for v, h in zip(value, args,
                                                                               strict=True))
    if origin in (Mapping, dict) or hint in (Mapping, dict):
        return isinstance(value, Mapping)
    if isinstance(hint, type):
        return isinstance(value, hint)
    return True  # an annotation this checker does not model: leave it to __post_init__


def _type_name(hint: Any) -> str:
    text = hint.__name__ if isinstance(hint, type) else str(hint)
    text = text.replace("typing.", "").replace("collections.abc.", "")
    return text.replace("NoneType", "None")


@dataclass_transform(frozen_default=True, kw_only_default=True)
def settings(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen, keyword-only dataclass that checks its fields when built.

    Unknown field names raise a TypeError listing the valid ones; values whose type does not
    match the annotation raise a TypeError naming the field, the value and the type expected.
    The class's own ``__post_init__`` then checks ranges.
    """
    cls = dataclasses.dataclass(frozen=True, kw_only=True)(cls)
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    init: Callable[..., None] = cls.__init__  # type: ignore[misc]

    @functools.wraps(init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        if args:
            raise TypeError(f"{cls.__name__} takes keyword arguments only "
                            f"(fields: {', '.join(names)})")
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise TypeError(f"{cls.__name__} has no field {', '.join(map(repr, unknown))}; "
                            f"valid fields: {', '.join(names)}")
        for name, value in kwargs.items():
            hint = hints[name]
            if get_origin(hint) is Literal and not _matches(value, hint):
                choices = " or ".join(repr(a) for a in get_args(hint))
                raise ValueError(f"{cls.__name__}.{name} must be {choices}, got {value!r}")
            if not _matches(value, hint):
                raise TypeError(f"{cls.__name__}.{name} must be {_type_name(hints[name])}, "
                                f"got {_describe(value)}")
        init(self, **kwargs)

    cls.__init__ = __init__  # type: ignore[method-assign]
    return cls


def field_names(cls: type) -> list[str]:
    """The field names of a settings class (or instance)."""
    return [f.name for f in dataclasses.fields(cls)]


def positive_or_none(owner: str, name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise ValueError(f"{owner}.{name} must be a positive int or None, got {value!r}")




def _convert(text: str, hint: Any, where: str) -> Any:
    """``text`` as a value of the annotated type ``hint`` (bool, int, float, str, None)."""
    options = get_args(hint) if get_origin(hint) in (Union, types.UnionType) else (hint,)
    if type(None) in options and text.lower() in ("none", "null"):
        return None
    for option in options:
        if option is bool and text.lower() in ("1", "true", "yes", "on", "0", "false", "no",
                                               "off"):
            return text.lower() in ("1", "true", "yes", "on")
        if option is int:
            try:
                return int(text)
            except ValueError:
                continue
        if option is float:
            try:
                return float(text)
            except ValueError:
                continue
        if get_origin(option) is Literal and text in get_args(option):
            return text
        if option is str:
            return text
    raise ValueError(f"{where}: cannot read {text!r} as {_type_name(hint)}")


def replace_from_strings(base: T, items: Sequence[str]) -> T:
    """``base`` (a settings object) with ``KEY=VALUE`` strings applied, typed by its fields.

    Example: ``replace_from_strings(WarpSettings(), ["iterations=5", "fused_tree=0"])``; a
    mapping field takes one entry at a time over its current ones, e.g.
    ``replace_from_strings(planner, ["options.iterations=4"])``.

    Raises:
        ValueError: an item that is not KEY=VALUE, an unknown key (the message lists the valid
            ones) or a value that does not read as the field's type.
    """
    cls = type(base)
    hints = typing.get_type_hints(cls)
    names = field_names(cls)
    changes: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"{item!r} is not KEY=VALUE")
        key, dot, entry = key.partition(".")
        if key not in names:
            raise ValueError(f"{cls.__name__} has no field {key!r}; valid fields: "
                             f"{', '.join(names)}")
        if dot:  # one entry of a mapping field, e.g. options.iterations=4
            if get_origin(hints[key]) not in (Mapping, dict):
                raise ValueError(f"{item!r}: {cls.__name__}.{key} is not a mapping, so it "
                                 f"takes {key}=VALUE, not {key}.NAME=VALUE")
            if not entry:
                raise ValueError(f"{item!r} names no entry of {cls.__name__}.{key}: write "
                                 f"{key}.NAME=VALUE")
            mapping = dict(changes.get(key, getattr(base, key)))
            mapping[entry] = _literal(value.strip())
            changes[key] = mapping
            continue
        changes[key] = _convert(value.strip(), hints[key], f"{cls.__name__}.{key}")
    return dataclasses.replace(base, **changes)  # type: ignore[type-var]


def _literal(text: str) -> Any:
    """A mapping entry's value: a Python literal (``4``, ``0.5``, ``True``), else the text."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text
