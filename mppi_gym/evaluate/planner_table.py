"""Every sampling planner on every task: the sweep's cells and its runner (the table it writes:
:mod:`mppi_gym.evaluate.planner_results`).

One cell is one (planner, task) pair, run by ``mppi-gym eval`` itself (the one evaluation loop)
on the CPU with the ``mujoco`` engine and the task's own K and T (risk-aware MPPI, which needs
K to be a multiple of the V model variants, the next multiple where it is not one):

    mppi-gym eval ID --agent PLANNER --engine mujoco --episodes 10 --seed 9000 \\
        --env-kwarg ... --no-plots --json --out ROOT/runs/<cell>__<planner>

Its report, ``ROOT/runs/<cell>__<planner>/episodes.json``, is the cell's JSON: episodes with
success, time to success and act times, the planner's settings, K, T, machine and command.
:func:`run_sweep` runs the cells whose report is missing, incomplete or was made by another
command (so a stopped sweep resumes where it stopped), one process per cell; then
:func:`~mppi_gym.evaluate.planner_results.write_results` writes ``ROOT/RESULTS.md`` from
whatever reports are there:

- planner x task: successes n/N, median time to success over the successes, act median;
- risk-aware MPPI against MPPI on the tasks whose variants differ most from one another
  (PandaPushObjects with object E, the T shape; OmniPushBox from start B; MobilePickPlace),
  with the failure rate: risk-aware MPPI at MPPI's K (K / V sequences) and at MPPI's number
  of sequences (``risk-kv``: K x V rollouts, each of the K sequences on all V variants).

``extra`` options (``scripts/planner_sweep.py --engine warp --samples 1024``, the device
sweep) are appended to every cell's command, and the table says which engine, K and machine
each report ran on.

Seeds 9000-9009: no run, tuning or paper row before this sweep used them (benchmarks/NOTES.md,
``mppi_gym.paper.rows``), so no planner's defaults were chosen on them.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import shlex
import subprocess
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mppi_gym.envs.registry import TASKS
from mppi_gym.planners import PLANNERS

__all__ = ["FIRST_SEED", "NUM_SEEDS", "REPORT", "RISK_EQUAL_SEQUENCES", "Cell", "default_settings",
           "eval_argv", "is_done", "run_dir", "run_sweep", "sweep_cells"]

FIRST_SEED = 9000
NUM_SEEDS = 10
REPORT = "episodes.json"  # what mppi-gym eval writes into its --out folder


@dataclasses.dataclass(frozen=True)
class Cell:
    """One task (an id and its options) and the planners that run on it.

    Attributes:
        key: the cell's name in folder names and tables (``PointNav``, ``OmniPushBox_B``).
        env_id: the registered id.
        env_kwargs: ``gym.make`` options (``--env-kwarg``), e.g. ``{"start": "B"}``.
        planners: the planners of this cell.
        risk: whether the cell is one of risk-aware MPPI against MPPI.
    """

    key: str
    env_id: str
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    planners: tuple[str, ...] = tuple(PLANNERS)
    risk: bool = False


def _short(env_id: str) -> str:
    return env_id.split("/")[-1].rsplit("-v", 1)[0]


# The variants of mppi_gym.paper.rows where the model variants disagree the most: object E (the
# T shape, the paper's 66.7 %), start B (off the line, turned), and the pick and place.
RISK_VARIANTS: tuple[tuple[str, str, Mapping[str, Any]], ...] = (
    ("PandaPushObjects_E", "mppi_gym/PandaPushObjects-v0", {"object": "E"}),
    ("OmniPushBox_B", "mppi_gym/OmniPushBox-v0", {"start": "B"}),
    ("MobilePickPlace", "mppi_gym/MobilePickPlace-v0", {}),
)


# Risk-aware MPPI at MPPI's number of sequences: K x V rollouts (a planner of the risk cells
# only; its command is ``--agent risk --samples K V``).
RISK_EQUAL_SEQUENCES = "risk-kv"


def sweep_cells(planners: Sequence[str] = tuple(PLANNERS)) -> list[Cell]:
    """Every registered task with its default options and every planner of ``planners``, then
    the risk variants with MPPI, risk-aware MPPI and (with ``risk``) :data:`RISK_EQUAL_SEQUENCES`
    (a variant that is a task's default cell, MobilePickPlace, is that cell, marked ``risk``,
    with ``risk-kv`` added)."""
    cells = []
    risk_keys = {key for key, _, _ in RISK_VARIANTS}
    equal = (RISK_EQUAL_SEQUENCES,) if "risk" in planners else ()
    for spec in TASKS:
        key = _short(spec.id)
        risky = key in risk_keys
        cells.append(Cell(key, spec.id, {}, tuple(planners) + (equal if risky else ()),
                          risk=risky))
    trio = tuple(p for p in ("mppi", "risk") if p in planners) + equal
    for key, env_id, kwargs in RISK_VARIANTS:
        if key not in {c.key for c in cells} and trio:
            cells.append(Cell(key, env_id, dict(kwargs), trio, risk=True))
    return cells


def run_dir(root: Path, cell: Cell, planner: str) -> Path:
    """The folder of one cell's eval report."""
    return root / "runs" / f"{cell.key}__{planner}"


def eval_argv(cell: Cell, planner: str, out: Path, *, seed: int = FIRST_SEED,
              episodes: int = NUM_SEEDS, extra: Sequence[str] = ()) -> list[str]:
    """The ``mppi-gym eval`` arguments of one cell (``extra``: more options, e.g. a smaller K
    for a smoke run; they are part of the command a finished run is matched by)."""
    agent = "risk" if planner == RISK_EQUAL_SEQUENCES else planner
    engine = _option(extra, "--engine") or "mujoco"  # the sweep's engine instead of mujoco
    extra = _without(extra, "--engine")
    argv = ["eval", cell.env_id, "--agent", agent, "--engine", engine, "--episodes",
            str(episodes), "--seed", str(seed)]
    for key, value in cell.env_kwargs.items():
        argv += ["--env-kwarg", f"{key}={_literal(value)}"]
    if planner == "risk":  # before extra: an explicit --samples there wins (the last one)
        argv += _risk_samples(cell, _samples(extra))
    if planner == RISK_EQUAL_SEQUENCES:  # after extra: K x V of the K the others run with
        argv += _equal_sequences(cell, _samples(extra))
        extra = _without(extra, "--samples")
    return [*argv, *extra, "--no-plots", "--json", "--out", str(out)]


def _option(argv: Sequence[str], name: str) -> str | None:
    """The value of the last ``name VALUE`` in ``argv`` (None if absent)."""
    value = None
    for i, arg in enumerate(argv[:-1]):
        if arg == name:
            value = argv[i + 1]
    return value


def _samples(argv: Sequence[str]) -> int | None:
    """K of ``--samples K`` in ``argv`` (None if absent)."""
    value = _option(argv, "--samples")
    return None if value is None else int(value)


def _without(argv: Sequence[str], name: str) -> list[str]:
    """``argv`` less every ``name VALUE``."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == name:
            skip = True
        else:
            out.append(arg)
    return out


def _k_and_v(cell: Cell, samples: int | None) -> tuple[int, int]:
    from mppi_gym.envs.registry import make_task

    config = make_task(cell.env_id, **dict(cell.env_kwargs)).mppi
    return (samples or config.num_samples), config.num_variants


def _risk_samples(cell: Cell, samples: int | None = None) -> list[str]:
    """``--samples K'`` where K (the task's, or ``samples``) is no multiple of its V variants:
    risk-aware MPPI rolls every sequence out on all V (K = S x V, S > 2) and refuses another
    K, so it gets the next multiple, S = ceil(K / V) sequences (OmniPushBox: K 300, V 8 ->
    304); nothing where K already is one."""
    k, v = _k_and_v(cell, samples)
    return [] if k % v == 0 else ["--samples", str(-(-k // v) * v)]


def _equal_sequences(cell: Cell, samples: int | None = None) -> list[str]:
    """``--samples K V``: risk-aware MPPI with as many sequences as MPPI has samples."""
    k, v = _k_and_v(cell, samples)
    return ["--samples", str(k * v)]


def _literal(value: Any) -> str:
    """``value`` as ``--env-kwarg`` reads it back (a Python literal; a bare word is a
    string): ``B`` for "B", ``'1'`` for "1", ``2`` for 2."""
    if isinstance(value, str):
        try:
            ast.literal_eval(value)
        except (ValueError, SyntaxError):
            return value  # reads back as this string
    return repr(value)


def _without_out(argv: Sequence[str]) -> list[str]:
    """``argv`` less ``--out DIR``: a run moved with its folder is still the same run."""
    return _without(argv, "--out")


def is_done(report: Path, argv: Sequence[str]) -> bool:
    """Whether ``report`` holds a complete run of exactly ``argv`` (less ``--out``), made
    with the planner settings that command gets today (a changed default makes it stale)."""
    try:
        doc = json.loads(report.read_text())
    except (OSError, ValueError):
        return False
    command = shlex.split(str(doc.get("command", "")))[1:]  # less "mppi-gym"
    return (bool(doc.get("complete")) and _without_out(command) == _without_out(argv)
            and default_settings(doc))


def default_settings(doc: Mapping[str, Any]) -> bool:
    """Whether every planner agent of a report ran with its planner's default settings (the
    sweep passes none)."""
    for agent in doc.get("agents") or []:
        planner = (agent.get("settings") or {}).get("planner") or {}
        cls = PLANNERS.get(str(planner.get("name")))
        if cls is None:
            continue
        today = json.loads(json.dumps(dataclasses.asdict(cls.Settings())))
        if planner.get("settings") != today:
            return False
    return True


def _subprocess_eval(argv: Sequence[str]) -> int:
    """Run ``mppi-gym ARGV`` in a process of its own (a cell that crashes stops no other)."""
    return subprocess.call([sys.executable, "-m", "mppi_gym.cli", *argv])


def run_sweep(root: Path, cells: Iterable[Cell], *, seed: int = FIRST_SEED,
              episodes: int = NUM_SEEDS, extra: Sequence[str] = (),
              run: Callable[[Sequence[str]], int] = _subprocess_eval,
              log: Callable[[str], None] = print) -> list[tuple[Cell, str, int]]:
    """Run every cell and planner whose report is not a complete run of its command.

    Returns (cell, planner, exit status) of the runs made; a failed one is logged and the
    sweep goes on (its report says why it stopped, and the next sweep runs it again).
    """
    made = []
    for cell in cells:
        for planner in cell.planners:
            out = run_dir(root, cell, planner)
            argv = eval_argv(cell, planner, out, seed=seed, episodes=episodes, extra=extra)
            if is_done(out / REPORT, argv):
                log(f"done already: {cell.key} {planner}")
                continue
            log("mppi-gym " + shlex.join(argv))
            code = run(argv)
            if code != 0:
                log(f"failed (exit status {code}): {cell.key} {planner}")
            made.append((cell, planner, code))
    return made
