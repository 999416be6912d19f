"""The options every planning command shares, declared once: engine, K, T, planner, seed, ...

Each command module declares its own options; :func:`mppi_gym.cli.build_parser` adds this
group to the commands that plan (``run``, ``serve``, ``view``, ``eval``, ``compare``,
``soak``, ``profile``, ``reproduce``, ``bench``), with the pieces that command uses
(:class:`Shared`), so that an option is spelt, typed and explained alike everywhere:

    --engine NAME              the rollout engine (auto = warp on a CUDA GPU, else mujoco)
    --samples K (--k)          K rollouts per plan; the task's default where not given
    --horizon T                T control steps per plan; the task's default where not given
    --seed N                   the planner's noise and the first episode's seed
    --engine-option KEY=VALUE  a field of the engine's settings over the task's
    --planner NAME             the sampling planner (mppi, ps, cem, annealed, risk, or one
                               defined outside the package: MODULE:CLASS, FILE.py:CLASS)
    --planner-setting K=V      a field of the planner's settings (PLANNER.K=V where a command
                               runs several planners: eval, compare)
    --planner-option KEY=VALUE a field of the task's PlannerSettings (its model copies)
    --env-kwarg KEY=VALUE      passed to gym.make (VALUE as a Python literal)

Values are checked by the settings they end in (``MPPIConfig`` says that K must be >= 1), so a
mistake reads the same from every command. :func:`env_kwargs` reads ``--env-kwarg`` items.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
from collections.abc import Sequence
from typing import Any

from mppi_gym.engines import ENGINE_CHOICES
from mppi_gym.planners import planner_class
from mppi_gym.settings.arguments import non_negative_int

__all__ = ["ALL", "Shared", "add_shared_arguments", "env_kwargs", "planner_name"]


def planner_name(text: str) -> str:
    """An argparse type for ``--planner``: a registered planner's name or ``MODULE:CLASS`` /
    ``FILE.py:CLASS`` of one defined outside the package, checked (imported) while the
    arguments are read, so that a wrong one fails before the world is built."""
    try:
        planner_class(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


@dataclasses.dataclass(frozen=True)
class Shared:
    """Which of the shared options a command takes, and the defaults it gives them.

    Attributes:
        engine: ``--engine`` (a command that plans on one fixed engine, e.g. profile's warp,
            leaves it out).
        samples, horizon, seed: ``--samples`` (alias ``--k``), ``--horizon``, ``--seed``.
        samples_default, seed_help: the command's default K (None: the task's) and what its
            seed seeds.
        engine_options: ``--engine-option`` (KEY=VALUE over the one engine's settings).
        planner: ``--planner``; planner_settings: ``--planner-setting`` (``"plain"``:
            KEY=VALUE of ``--planner``'s settings, ``"qualified"``: PLANNER.KEY=VALUE, for a
            command that runs several planners, ``""``: none).
        planner_options: ``--planner-option``; env_kwargs: ``--env-kwarg``.
    """

    engine: bool = True
    samples: bool = True
    horizon: bool = True
    seed: bool = True
    samples_default: int | None = None
    seed_help: str = "episode i uses seed + i; also the planner's noise seed"
    engine_options: bool = True
    planner: bool = True
    planner_settings: str = "plain"
    planner_options: bool = True
    env_kwargs: bool = True


ALL = Shared()


def add_shared_arguments(parser: argparse.ArgumentParser, shared: Shared = ALL) -> None:
    """Add the options ``shared`` names to ``parser``, as one argument group."""
    group = parser.add_argument_group("planning (the options every planning command shares)")
    if shared.engine:
        group.add_argument("--engine", default="auto", choices=ENGINE_CHOICES,
                           help="rollout engine; auto = warp on a CUDA GPU, else mujoco")
    if shared.samples:
        default = shared.samples_default
        shown = "the task's" if default is None else str(default)
        group.add_argument("--samples", "--k", dest="samples", type=int, default=default,
                           metavar="K", help=f"K rollouts per plan (default: {shown})")
    if shared.horizon:
        group.add_argument("--horizon", type=int, default=None, metavar="T",
                           help="T control steps per plan (default: the task's)")
    if shared.seed:
        group.add_argument("--seed", type=non_negative_int, default=0, help=shared.seed_help)
    if shared.engine_options:
        group.add_argument("--engine-option", action="append", default=[], metavar="KEY=VALUE",
                           help="a field of the engine's settings over the task's, e.g. "
                                "iterations=4 or device=cpu for warp, nthread=1 for mujoco "
                                "(see mppi_gym.settings)")
    if shared.planner:
        group.add_argument("--planner", default="mppi", type=planner_name, metavar="NAME",
                           help="the sampling planner: mppi (the paper's), ps (predictive "
                                "sampling), cem (cross-entropy), annealed (DIAL-MPC-style), "
                                "risk (risk-aware MPPI over the randomized variants), or one "
                                "of your own: MODULE:CLASS or FILE.py:CLASS, a "
                                "SamplingPlanner subclass")
    if shared.planner_settings in ("plain", "qualified"):
        plain = shared.planner_settings == "plain"
        group.add_argument("--planner-setting", action="append", default=[],
                           metavar="KEY=VALUE" if plain else "PLANNER.KEY=VALUE",
                           help=("a field of the planner's settings, e.g. elite_fraction=0.2 "
                                 "for cem" if plain else "a field of one planner agent's "
                                 "settings, e.g. cem.elite_fraction=0.2")
                           + " (see mppi_gym.planners)")
    elif shared.planner_settings:
        raise ValueError(f"planner_settings is 'plain', 'qualified' or '', not "
                         f"{shared.planner_settings!r}")
    if shared.planner_options:
        group.add_argument("--planner-option", action="append", default=[], metavar="KEY=VALUE",
                           help="a field of the task's PlannerSettings over its own, e.g. "
                                "substeps=1 (the planner's physics steps per control step) or "
                                "options.iterations=4 (one MjOption field of its model copies)")
    if shared.env_kwargs:
        group.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                           help="passed to gym.make, e.g. goal_pose=2 (VALUE as a Python "
                                "literal)")


def env_kwargs(items: Sequence[str]) -> dict[str, Any]:
    """``--env-kwarg`` items as ``gym.make`` keywords; a bare word is a string.

    Raises:
        ValueError: an item that is not ``KEY=VALUE`` with an identifier for KEY.
    """
    kwargs: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.isidentifier():
            raise ValueError(f"--env-kwarg wants KEY=VALUE, got {item!r}")
        try:
            kwargs[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            kwargs[key] = value
    return kwargs
