"""Typed, frozen settings: MPPI, each engine's, and a task's planner settings.

Each class is a frozen dataclass that checks its fields where it is written: an unknown name
raises a TypeError listing the valid ones, a wrong type or range the value and what to pass.
Nothing here imports the rest of the package.

    MPPIConfig(num_samples=1024, horizon=8)        # the planner's sampling settings
    WarpSettings(iterations=5, nconmax=16)         # one engine's settings
    PlannerSettings(options={"iterations": 10},    # a task's planner copies: MjOption fields,
                    compiler={"fusestatic": True}, # MjSpec compiler fields
                    warp=WarpSettings(iterations=5))  # and per-engine settings

:func:`replace_from_strings` reads ``KEY=VALUE`` strings (``--engine-option``) into them.
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal, TypeVar, Union, dataclass_transform, get_args, get_origin

import mujoco
import numpy as np

__all__ = [
    "ENGINE_SETTINGS",
    "EngineSettings",
    "MPPIConfig",
    "MjxSettings",
    "MujocoSettings",
    "NoiseKind",
    "PlannerSettings",
    "WarpSettings",
    "field_names",
    "replace_from_strings",
]

T = TypeVar("T")

NoiseKind = Literal["halton", "gaussian"]


# --------------------------------------------------------------------------- checking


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


def _positive(owner: str, name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise ValueError(f"{owner}.{name} must be a positive int or None, got {value!r}")


# --------------------------------------------------------------------------- MPPI


@settings
class MPPIConfig:
    """MPPI settings; every task ships its defaults (``Task.default_mppi``).

    Attributes:
        num_samples: K rollouts per control step.
        horizon: T control steps per rollout.
        sigma: noise standard deviation, one value or one per control dimension (control units).
        gamma: discount of the per-step cost over the horizon, in (0, 1].
        beta: initial inverse temperature (adapted each step from eta).
        eta_min, eta_max: bounds on eta, the sum of unnormalised weights (paper: 5 < eta < 10).
        noise: ``"halton"`` (Halton splines, the paper's) or ``"gaussian"``.
        knots: spline knots over the horizon for Halton noise.
        num_variants: V randomized model variants (V <= K); rollout k uses variant k mod V.
        mean_sample: keep one sample with zero noise (the warm start itself).
        brake_sample: keep one all-zero control sequence (stop / zero torque).
        seed: seeds the noise and the variants.
    """

    num_samples: int = 256
    horizon: int = 16
    sigma: float | tuple[float, ...] = 0.5
    gamma: float = 1.0
    beta: float = 1.0
    eta_min: float = 5.0
    eta_max: float = 10.0
    noise: NoiseKind = "halton"
    knots: int = 4
    num_variants: int = 8
    mean_sample: bool = True
    brake_sample: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if self.num_samples < 1:
            raise ValueError(f"num_samples (K) must be >= 1, got {self.num_samples}")
        if self.horizon < 1:
            raise ValueError(f"horizon (T) must be >= 1, got {self.horizon}")
        sigma = np.atleast_1d(np.asarray(self.sigma, dtype=float))
        if sigma.size == 0 or not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ValueError(f"sigma must be finite and >= 0, got {self.sigma}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in (0, 1], got {self.gamma}")
        if not (np.isfinite(self.beta) and self.beta > 0):
            raise ValueError(f"beta must be > 0, got {self.beta}")
        if not 0.0 < self.eta_min < self.eta_max:
            raise ValueError(
                f"eta bounds must satisfy 0 < eta_min < eta_max, got eta_min={self.eta_min}, "
                f"eta_max={self.eta_max}"
            )
        if self.eta_max > self.num_samples:
            raise ValueError(f"eta_max={self.eta_max} exceeds num_samples={self.num_samples}: "
                             "eta is at most K, so beta would grow without bound")
        if self.knots < 2:
            raise ValueError(f"knots must be >= 2, got {self.knots}")
        if not 1 <= self.num_variants <= self.num_samples:
            raise ValueError(f"num_variants must lie in [1, num_samples={self.num_samples}], "
                             f"got {self.num_variants}")
        special = int(self.mean_sample) + int(self.brake_sample)
        if special >= self.num_samples and special > 0:
            raise ValueError(f"num_samples={self.num_samples} leaves no noisy sample beside the "
                             f"{special} special samples; raise num_samples")

    def sigma_vector(self, nu: int) -> np.ndarray:
        """(nu,) per-dimension sigma."""
        sigma = np.atleast_1d(np.asarray(self.sigma, dtype=float))
        if sigma.shape == (1,):
            return np.full(nu, sigma[0])
        if sigma.shape != (nu,):
            raise ValueError(f"sigma has {sigma.shape[0]} entries but the model has nu={nu} "
                             "controls; give one value or one per control")
        return sigma


# --------------------------------------------------------------------------- engines


@settings
class MujocoSettings:
    """The ``mujoco`` engine (MuJoCo C through ``mujoco.rollout``).

    Attributes:
        nthread: worker threads; None: one per CPU core.
    """

    nthread: int | None = None

    def __post_init__(self) -> None:
        _positive("MujocoSettings", "nthread", self.nthread)


@settings
class MjxSettings:
    """The ``mjx`` engine (MJX, pure JAX).

    Attributes:
        iterations, ls_iterations: constraint-solver (line-search) iterations per physics step
            in the engine's model copies; None keeps the model's own. Vmapped, every sample runs
            until the slowest has converged or the cap, so a small cap bounds the step time.
    """

    iterations: int | None = None
    ls_iterations: int | None = None

    def __post_init__(self) -> None:
        _positive("MjxSettings", "iterations", self.iterations)
        _positive("MjxSettings", "ls_iterations", self.ls_iterations)


@settings
class WarpSettings:
    """The ``warp`` engine (MuJoCo Warp, the horizon as one CUDA graph).

    Attributes:
        device: a Warp device (``"cuda:0"``, ``"cpu"``, ...); None: the first CUDA device, else
            Warp's CPU device (slow, for tests).
        nconmax: contacts per world to allocate (MuJoCo Warp pools nconmax x K for all worlds);
            None: enough for every contact the model can make (``contact_buffer_sizes``).
        njmax: constraint rows per world to allocate; None: as for nconmax.
        iterations, ls_iterations: constraint-solver (line-search) iterations per physics step;
            None keeps the model's own.
        graph_conditional: True runs the solver loop inside the CUDA graph until every world has
            converged; False always runs ``iterations`` iterations (with thousands of worlds one
            nearly always needs the most, so a small fixed count is often faster); None: MuJoCo
            Warp's choice.
        fused_tree: run each of the physics step's three backward passes over the kinematic
            tree (subtree centres of mass, composite inertia, RNE forces) as one kernel launch
            instead of one per tree level; the same sums (``mppi_gym.engines.warp.tree``).
        skip_unrecorded_sensors: physics steps whose sensors are not recorded (all but the last
            substep of a control step) skip the sensor stages. Sensors do not feed back into the
            dynamics; models with sensor histories or plugins always run them.
    """

    device: str | None = None
    nconmax: int | None = None
    njmax: int | None = None
    iterations: int | None = None
    ls_iterations: int | None = None
    graph_conditional: bool | None = None
    fused_tree: bool = True
    skip_unrecorded_sensors: bool = True

    def __post_init__(self) -> None:
        for name in ("nconmax", "njmax", "iterations", "ls_iterations"):
            _positive("WarpSettings", name, getattr(self, name))


EngineSettings = MujocoSettings | MjxSettings | WarpSettings
ENGINE_SETTINGS: dict[str, type[Any]] = {
    "mujoco": MujocoSettings,
    "mjx": MjxSettings,
    "warp": WarpSettings,
}


# --------------------------------------------------------------------------- planner


def _option_fields() -> list[str]:
    return sorted(a for a in dir(mujoco.MjOption()) if not a.startswith("_"))


def _compiler_fields() -> list[str]:
    return sorted(a for a in dir(mujoco.MjSpec().compiler) if not a.startswith("_"))


@settings
class PlannerSettings:
    """How a task's planner copies differ from its world; every task ships its defaults.

    Attributes:
        options: MjOption fields set in the planner's model copies only, e.g. ``{"iterations":
            10}``; the world keeps the model's own.
        compiler: MjSpec compiler fields for the planner's copies only, e.g. ``{"fusestatic":
            True}``: joint-less bodies merged into their parents, the same dynamics with fewer
            kinematic-tree levels (each level is a GPU kernel launch).
        mujoco, mjx, warp: each engine's settings for this task's planner.
    """

    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    compiler: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    mujoco: MujocoSettings = dataclasses.field(default_factory=MujocoSettings)
    mjx: MjxSettings = dataclasses.field(default_factory=MjxSettings)
    warp: WarpSettings = dataclasses.field(default_factory=WarpSettings)

    def __post_init__(self) -> None:
        for what, given, valid in (("options", self.options, _option_fields()),
                                   ("compiler", self.compiler, _compiler_fields())):
            unknown = sorted(set(given) - set(valid))
            if unknown:
                kind = "mujoco.MjOption" if what == "options" else "MjSpec.compiler"
                raise ValueError(f"PlannerSettings.{what}: {', '.join(map(repr, unknown))} "
                                 f"{'is' if len(unknown) == 1 else 'are'} not a field of "
                                 f"{kind}; valid fields: {', '.join(valid)}")
        # Own copies: the caller's dicts may change later, these settings must not.
        object.__setattr__(self, "options", dict(self.options))
        object.__setattr__(self, "compiler", dict(self.compiler))

    def engine(self, name: str) -> Any:
        """The settings of the engine called ``name`` (mujoco, mjx or warp)."""
        if name not in ENGINE_SETTINGS:
            raise ValueError(f"unknown engine {name!r}; choose one of "
                             f"{', '.join(ENGINE_SETTINGS)}")
        return getattr(self, name)


# --------------------------------------------------------------------------- from strings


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

    Example: ``replace_from_strings(WarpSettings(), ["iterations=5", "fused_tree=0"])``.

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
        if key not in names:
            raise ValueError(f"{cls.__name__} has no field {key!r}; valid fields: "
                             f"{', '.join(names)}")
        changes[key] = _convert(value.strip(), hints[key], f"{cls.__name__}.{key}")
    return dataclasses.replace(base, **changes)  # type: ignore[type-var]
