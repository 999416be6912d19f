"""The runs behind the paper's tables: one JSON per row and engine, checked, made or imported.

Each row of :mod:`~mppi_gym.paper.rows` on one engine has exact settings
(:class:`RunSettings`: id, ``gym.make`` options, engine, episodes, first seed, K, T). Its run
is ``runs/<row>_<engine>.json`` (``..._k<K>.json`` for a K other than the row's), the document
``mppi-gym run --json`` writes (date, command, machine, settings, summary, every episode) with
a ``paper_row`` block: the row, its settings and where the run came from (made here at a commit,
or imported from a committed file).

:func:`check_record` decides whether a run is one of a row's: the recorded id, options,
engine, K, T, MPPI seed and every other MPPI setting (against the task's defaults now) and the
episode seeds must all be the row's. The same check decides whether a run already there is
reused (:func:`existing_run`), whether a committed file may be imported (:func:`import_file`)
and whether a table shows a run or says it is stale.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import subprocess
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from mppi_gym.paper.rows import PaperRow, all_rows
from mppi_gym.reports.provenance import now_utc
from mppi_gym.reports.report import jsonable, write_json

__all__ = ["QUICK", "ROOT", "ImportRefused", "RunSettings", "check_record", "display_path",
           "existing_run", "git_commit", "import_file", "load_json", "record_agent",
           "resolve_settings", "run_path", "simulator_changed"]

ROOT = Path(__file__).resolve().parents[2]  # the checkout (for paths in reports)
FABRICS_POLICY = "optimization fabrics"
# Options gym.make takes itself (not the task's).
GYM_OPTIONS = ("max_episode_steps", "disable_env_checker", "autoreset", "order_enforce")
# Engine settings that decide speed only: not part of a run's identity.
MACHINE_ONLY = ("nthread", "device")
# --quick: episodes per row, K, and an episode cap in control steps.
QUICK = {"episodes": 2, "samples": 16, "max_episode_steps": 30}


class ImportRefused(ValueError):
    """A run that is not one of a row's: the message says which settings differ."""


def norm(x: Any) -> Any:
    """``x`` as JSON would give it back (tuples as lists, mappings as dicts)."""
    return json.loads(json.dumps(x, default=jsonable))


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """What a row's run on one engine is: the identity every check compares.

    ``engine`` is ``"fabrics"`` for the fabrics rows (no K, T). ``explicit_k`` is True when K
    was asked for (``--samples``) rather than being the row's: the file name then says K.
    """

    row: str
    agent: str
    env_id: str
    env_kwargs: Mapping[str, Any]
    engine: str
    episodes: int
    seed: int
    samples: int | None
    horizon: int | None
    explicit_k: bool = False

    def as_dict(self) -> dict[str, Any]:
        """The settings as JSON (what ``paper_row.settings`` records)."""
        out = norm(dataclasses.asdict(self))
        out.pop("explicit_k")
        return out

    @property
    def file_name(self) -> str:
        """``<row>_<engine>.json``, or ``<row>_<engine>_k<K>.json`` for an asked-for K."""
        tail = f"_k{self.samples}" if self.explicit_k else ""
        return f"{self.row}_{self.engine}{tail}.json"

    def describe(self) -> str:
        """E.g. ``mujoco, K 256, T 16, 100 episodes from seed 0``."""
        head = self.engine if self.samples is None else (
            f"{self.engine}, K {self.samples}, T {self.horizon}")
        return f"{head}, {self.episodes} episodes from seed {self.seed}"


def task_options(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The options of ``gym.make`` that go to the task (not gym's own)."""
    return {k: v for k, v in env_kwargs.items() if k not in GYM_OPTIONS}


@functools.lru_cache(maxsize=64)
def _defaults(env_id: str, options: str
              ) -> tuple[dict[str, Any], dict[str, dict[str, Any]], dict[str, Any]]:
    from mppi_gym.envs import make_task

    task = make_task(env_id, **json.loads(options))
    engines = {name: norm(dataclasses.asdict(task.planner.engine(name)))
               for name in ("mujoco", "mjx", "warp")}
    return norm(dataclasses.asdict(task.mppi)), engines, norm(dataclasses.asdict(task.weights))


def task_defaults(env_id: str, env_kwargs: Mapping[str, Any]
                  ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """The task's MPPI settings and each engine's settings now, as JSON (built once)."""
    config, engines, _ = _defaults(env_id, json.dumps(norm(task_options(env_kwargs)),
                                                      sort_keys=True))
    return config, engines


def task_weights(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The task's cost weights now, as JSON (what a run records as ``cost_weights``)."""
    return _defaults(env_id, json.dumps(norm(task_options(env_kwargs)), sort_keys=True))[2]


def resolve_settings(row: PaperRow, engine: str, samples: int | None = None,
                     quick: bool = False) -> RunSettings:
    """The settings of ``row`` on ``engine`` (a concrete one): the row's, with K = ``samples``
    where given, and :data:`QUICK`'s episodes, K and episode cap under ``quick``."""
    if row.agent == "fabrics":
        engine = "fabrics"
    run = row.run_for(engine)
    env_kwargs = dict(run.env_kwargs)
    episodes = run.episodes or row.episodes
    if quick:
        episodes = QUICK["episodes"]
        cap = env_kwargs.get("max_episode_steps")
        env_kwargs["max_episode_steps"] = min(cap or QUICK["max_episode_steps"],
                                              QUICK["max_episode_steps"])
    if row.agent == "fabrics":
        k = horizon = None
    else:
        config, _ = task_defaults(row.env_id, env_kwargs)
        k = samples or (QUICK["samples"] if quick else None) or run.samples or config[
            "num_samples"]
        horizon = config["horizon"]
    return RunSettings(row.key, row.agent, row.env_id, norm(env_kwargs), engine, episodes,
                       run.seed if run.seed is not None else row.seed, k, horizon,
                       explicit_k=samples is not None and row.agent != "fabrics")


def _seeds(seeds: Sequence[Any]) -> str:
    if not seeds:
        return "no episodes"
    if len(seeds) == 1:
        return f"1 episode, seed {seeds[0]}"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{len(seeds)} episodes, seeds {seeds[0]}-{seeds[-1]}"
    return f"{len(seeds)} episodes, seeds {seeds[:5]}{'...' if len(seeds) > 5 else ''}"


def check_record(record: Mapping[str, Any], s: RunSettings) -> list[str]:
    """Why ``record`` (a run of ``mppi-gym run --json``, of ``scripts/panda_tables.py``'s
    ``runs`` or of ``scripts/fabrics_eval.py``) is not ``s``'s run, one reason each; empty when
    it is. Settings a record predates (a field it does not have) are not compared."""
    out = []
    if record.get("env_id") != s.env_id:
        out.append(f"env id {record.get('env_id')!r} != {s.env_id!r}")
    kwargs = norm(record.get("env_kwargs") or {})
    if kwargs != norm(s.env_kwargs):
        out.append(f"env kwargs {kwargs} != {norm(s.env_kwargs)}")
    if s.agent == "fabrics":
        if record.get("policy") != FABRICS_POLICY:
            out.append(f"policy {record.get('policy')!r} is not {FABRICS_POLICY!r}")
    else:
        if record.get("engine") != s.engine:
            out.append(f"engine {record.get('engine')!r} != {s.engine!r}")
        config = norm(record.get("config") or {})
        expect = {"num_samples": s.samples, "horizon": s.horizon, "seed": s.seed}
        names = {"num_samples": "K", "horizon": "T", "seed": "MPPI seed"}
        for key, want in expect.items():
            if config.get(key) != want:
                out.append(f"{names[key]} {config.get(key)} != {want}")
        default, engines = task_defaults(s.env_id, s.env_kwargs)
        for key, want in default.items():
            if key not in expect and key in config and config[key] != want:
                out.append(f"MPPI {key} {config[key]} != {want} (the task's default now)")
        recorded = norm(record.get("engine_settings") or {})
        for key, want in engines.get(s.engine, {}).items():
            if key not in MACHINE_ONLY and key in recorded and recorded[key] != want:
                out.append(f"{s.engine} {key} {recorded[key]} != {want} (the task's now)")
        # A run made before a cost term changed has the same settings as one made after it.
        weights = norm(record.get("cost_weights") or {})
        for key, want in task_weights(s.env_id, s.env_kwargs).items():
            if key in weights and weights[key] != want:
                out.append(f"cost weight {key} {weights[key]} != {want} (the task's now)")
    if record.get("complete") is False:
        out.append(f"incomplete ({record.get('stopped') or 'still running or stopped'})")
    seeds = [e.get("seed") for e in record.get("episodes") or []]
    want_seeds = list(range(s.seed, s.seed + s.episodes))
    if seeds != want_seeds:
        out.append(f"{_seeds(seeds)}, not {_seeds(want_seeds)}")
    return out


def load_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A JSON object from ``path``; a ValueError (one line) for a missing or broken file."""
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as err:
        raise ValueError(f"cannot read {path}: {err.strerror or err}") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not JSON: {err}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path} holds a JSON {type(doc).__name__}, not a run report")
    return doc


def run_path(out: Path, s: RunSettings) -> Path:
    """Where ``s``'s run goes under ``out``."""
    return out / "runs" / s.file_name


# The package whose physics an engine's rollouts (and the world, for every row) run on.
SIMULATOR = {"mujoco": "mujoco", "mjx": "mujoco-mjx", "warp": "mujoco-warp"}


def simulator_changed(record: Mapping[str, Any], s: RunSettings) -> str | None:
    """Why ``record`` was simulated by another MuJoCo generation than the one installed (its
    engine's package at another major.minor version), or None. A fabrics row is not
    compared: it runs in its own environment (scripts/fabrics_env.sh)."""
    from mppi_gym.reports.provenance import package_versions

    package = SIMULATOR.get(s.engine)
    recorded = ((record.get("machine") or {}).get("versions") or {}).get(package)
    if package is None or not recorded:
        return None
    installed = package_versions((package,))[package]
    if installed is None or recorded.split(".")[:2] == installed.split(".")[:2]:
        return None
    return f"made with {package} {recorded}, this is {installed}"


def existing_run(out: Path, s: RunSettings) -> tuple[dict[str, Any] | None, list[str]]:
    """The run of ``s`` already under ``out`` and why it cannot be reused: ``(doc, [])`` for
    one to reuse, ``(doc or None, reasons)`` otherwise (``["no run"]`` when there is none).
    A run simulated by another MuJoCo generation (:func:`simulator_changed`) is made again:
    its physics is not this one's."""
    path = run_path(out, s)
    if not path.exists():
        return None, ["no run"]
    try:
        doc = load_json(path)
    except ValueError as err:
        return None, [str(err)]
    changed = simulator_changed(doc, s)
    return doc, check_record(doc, s) + ([changed] if changed else [])


def display_path(path: str | os.PathLike[str]) -> str:
    """``path`` relative to the checkout where it is inside it."""
    full = Path(path).resolve()
    try:
        return str(full.relative_to(ROOT))
    except ValueError:
        return str(path)


def git_commit(path: str | os.PathLike[str] | None = None) -> str | None:
    """The checkout's commit (short), with ``+changes`` when the package's files differ
    from it; for ``path``, the last commit that changed that file (``+changes`` when the file
    differs from it, ``uncommitted`` when git does not have it). Where git cannot tell (a copy
    of the tree without ``.git``, as on a device machine), ``$MPPI_GYM_COMMIT`` or None."""
    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True,
                                  text=True, timeout=20, check=True).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None

    fallback = os.environ.get("MPPI_GYM_COMMIT") or None
    if path is not None:
        name = str(Path(path).resolve())
        if git("rev-parse", "--git-dir") is None:
            return fallback
        last = git("log", "-1", "--format=%h", "--", name)
        if not last:
            return "uncommitted"
        return last + ("+changes" if git("status", "--porcelain", "--", name) else "")
    head = git("rev-parse", "--short", "HEAD")
    if head is None:
        return fallback
    if git("status", "--porcelain", "--", "mppi_gym"):
        head += "+changes"
    return head


# --------------------------------------------------------------------------- import


def _records(doc: Mapping[str, Any], path: str) -> list[tuple[int | None, dict[str, Any]]]:
    """The runs of a report: its ``runs`` (a table of scripts/panda_tables.py) or itself."""
    if isinstance(doc.get("runs"), list):
        head = {k: doc.get(k) for k in ("date", "command", "machine")}
        return [(i, {**head, **r}) for i, r in enumerate(doc["runs"])]
    if "env_id" not in doc or "episodes" not in doc:
        raise ImportRefused(f"{path} is not a run report (no env_id and episodes)")
    return [(None, dict(doc))]


def record_agent(record: Mapping[str, Any]) -> str | None:
    """``"mppi"`` (a run of ``mppi-gym run`` or ``panda_tables.py``), ``"fabrics"`` (of
    ``fabrics_eval.py``) or None (another policy's, e.g. an RL baseline's)."""
    if record.get("policy") == FABRICS_POLICY:
        return "fabrics"
    if record.get("engine") and isinstance(record.get("config"), dict):
        return "mppi"
    return None


def _belongs(row: PaperRow, record: Mapping[str, Any]) -> bool:
    kwargs = norm(record.get("env_kwargs") or {})
    return (row.env_id == record.get("env_id") and row.agent == record_agent(record)
            and all(kwargs.get(k) == v for k, v in norm(row.env_kwargs).items()))


def import_file(path: str | os.PathLike[str], out: Path, rows: Sequence[PaperRow] | None = None,
                samples: int | None = None, force: bool = False,
                refusals: Callable[[dict[str, Any]], None] | None = None,
                write: bool = True) -> list[Path]:
    """Import the committed run(s) in ``path`` as rows' runs under ``out``; the files written
    (``write=False``: the files it would write, with the same checks, and nothing written).

    Every run in the file must be one of a row's (of ``rows``, default all; a run of no row
    in ``rows`` is skipped when ``rows`` is given), by :func:`check_record` against that row
    on the run's own engine (K = ``samples`` where given). Nothing is written unless every run
    is. A row that already has a valid run keeps it unless ``force``.

    Raises:
        ImportRefused: which run differs from which row, and how; ``refusals(entry)`` gets each
            refused (run, row) first, for the record of refused imports.
    """
    shown = display_path(path)
    doc = load_json(path)
    selected = tuple(rows) if rows is not None else all_rows()
    plans: list[tuple[Path, dict[str, Any]]] = []
    problems: list[str] = []
    commit = git_commit(path)
    for index, record in _records(doc, shown):
        where = shown if index is None else f"{shown} (run {index})"
        if record_agent(record) is None:
            problems.append(f"{where}: a run of {record.get('policy') or 'an unknown policy'}"
                            "; the rows are MPPI's and fabrics'")
            continue
        candidates = [r for r in selected if _belongs(r, record)]
        if not candidates:
            if rows is None:
                problems.append(f"{where}: no row runs {record.get('env_id')} with "
                                f"{record.get('env_kwargs')}")
            continue
        engine = "fabrics" if candidates[0].agent == "fabrics" else str(record.get("engine"))
        tried = [(r, resolve_settings(r, engine, samples)) for r in candidates]
        checked = [(r, s, check_record(record, s)) for r, s in tried]
        good = [(r, s) for r, s, p in checked if not p]
        if not good:
            row, s, reasons = min(checked, key=lambda c: len(c[2]))
            if refusals is not None:
                refusals({"source": shown, "index": index, "row": row.key, "engine": s.engine,
                          "problems": reasons, "commit": commit})
            problems.append(f"{where}: not a run of row {row.key} ({s.describe()}): "
                            f"{'; '.join(reasons)}")
            continue
        for row, s in good:
            target = run_path(out, s)
            old, _ = existing_run(out, s)
            # A valid run stays unless --force; one of another MuJoCo generation gives way
            # to an import of this one's.
            if old is not None and not force and not check_record(old, s) and (
                    simulator_changed(old, s) is None
                    or simulator_changed(record, s) is not None):
                source = old.get("paper_row", {}).get("source", {})
                problems.append(f"{where}: {display_path(target)} already holds a run of "
                                f"{row.key} ({source.get('path') or source.get('kind')}); "
                                "--force replaces it")
                continue
            paper_row = {"key": row.key, "settings": s.as_dict(), "source": {
                "kind": "import", "path": shown, "index": index, "commit": commit,
                "imported": now_utc()}}
            plans.append((target, {**record, "paper_row": paper_row}))
    if problems:
        raise ImportRefused("; ".join(problems))
    if not plans:
        raise ImportRefused(f"{shown}: no run in it is one of the rows asked for")
    if write:
        for target, document in plans:
            write_json(target, document)
    return [t for t, _ in plans]
