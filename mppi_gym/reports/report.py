"""JSON reports that say where they were measured: date, command, machine, then the payload.

:func:`write_report` writes a finished result once; :class:`IncrementalReport` rewrites its file
after every row, so a run that crashes (or is killed) keeps the measurements it finished. Both
write a temporary file and rename it over the target, so a reader never sees half a document.
:func:`check_output_path` (and :func:`output_path`, its argparse type) says before a run starts
whether its report could be written at all.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mppi_gym.reports.provenance import machine_info, now_utc


def jsonable(x: Any) -> Any:
    """``json.dump``'s fallback: NumPy scalars and arrays, dataclasses, anything float-like.

    Anything else becomes its ``str``: one odd value must not cost a report its measurements.
    """
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return dataclasses.asdict(x)
    if isinstance(x, Mapping):
        return dict(x)
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def check_output_path(path: str | os.PathLike[str]) -> Path:
    """``path`` as a :class:`Path` if a report can be written there (the file replaced, missing
    folders created), else a one-line ``ValueError``: for checking before a run, not after it.

    The file must be a regular file if it is there, and the nearest existing folder above it
    a folder a file can be made in (the report goes to a temporary file next to it, then is
    renamed): tried by making one and removing it.
    """
    target = Path(path)
    if str(path) == "" or target.is_dir():
        raise ValueError(f"cannot write {str(path)!r}: it is a directory")
    if target.exists() and not target.is_file():
        raise ValueError(f"cannot write {str(path)!r}: it is not a regular file")
    folder = target.absolute().parent
    while not folder.exists():  # the first folder that is there; write_json makes the rest
        folder = folder.parent
    if not folder.is_dir():
        raise ValueError(f"cannot write {str(path)!r}: {folder} is a file, not a directory")
    # A real file, made and removed: os.access answers from the permission bits, which say
    # yes to root even where nothing can be made (/proc, a read-only mount).
    try:
        fd, probe = tempfile.mkstemp(prefix=".mppi_gym_probe_", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ValueError(f"cannot write {str(path)!r}: directory {folder} is not writable "
                         f"({err.strerror or err})") from None
    return target


def output_path(text: str) -> Path:
    """An argparse type for a report's path: :func:`check_output_path` at parse time."""
    try:
        return check_output_path(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def report_document(payload: Mapping[str, Any], command: str) -> dict[str, Any]:
    """``{"date", "command", "machine", **payload}``; see :func:`machine_info` for machine."""
    return {"date": now_utc(), "command": command, "machine": machine_info(), **payload}


class ReportWriteError(OSError):
    """A report could not be written (a full disk, a folder gone or replaced mid-run): one
    line naming the file and the system's reason, for a command's ``error:`` line."""


def write_json(path: str | os.PathLike[str], doc: Mapping[str, Any]) -> None:
    """Write ``doc`` as indented JSON to ``path`` atomically, creating its folder; a
    :class:`ReportWriteError` where the system refuses."""
    target = Path(path)
    text = json.dumps(doc, indent=2, default=jsonable) + "\n"
    tmp = target.with_name(target.name + ".tmp")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(text)
        tmp.replace(target)
    except OSError as err:
        raise ReportWriteError(f"cannot write {str(path)!r}: {err.strerror or err}") from err


def write_report(path: str | os.PathLike[str], payload: Mapping[str, Any], command: str) -> None:
    """Write ``payload`` as JSON with the date, the machine and the command that made it."""
    write_json(path, report_document(payload, command))


class IncrementalReport:
    """A report whose row lists grow; the file is rewritten after every :meth:`add`.

    Args:
        path: where the JSON goes.
        payload: fields after date/command/machine; every list in it is a section rows can be
            added to (e.g. ``{"engines": [...], "rollout": [], "agent": []}``).
        command: the command line that made the report.
    """

    def __init__(self, path: str | os.PathLike[str], payload: Mapping[str, Any],
                 command: str) -> None:
        self.path = Path(path)
        self.doc = report_document(payload, command)
        self.write()

    def add(self, section: str, row: Mapping[str, Any], **fields: Any) -> None:
        """Append ``row`` to the list ``section``, set the top-level ``fields`` (a running
        summary, say) and rewrite the file."""
        rows = self.doc.get(section)
        if not isinstance(rows, list):
            sections = [k for k, v in self.doc.items() if isinstance(v, list)]
            raise KeyError(f"report has no row section {section!r}; sections: {sections}")
        rows.append(dict(row))
        self.doc.update(fields)
        self.write()

    def update(self, **fields: Any) -> None:
        """Set top-level fields (e.g. ``complete=True``) and rewrite the file."""
        self.doc.update(fields)
        self.write()

    def write(self) -> None:
        write_json(self.path, self.doc)


def mean_std(values: Sequence[float | None], digits: int | None = None, pm: str = "±") -> str:
    """``mean ± std`` of the finite values (None and nan skipped), with their count where some
    are missing; ``"-"`` for none. ``digits`` decimals, or None: 4 and 3 significant digits."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return "-"
    mean = sum(v) / len(v)
    std = math.sqrt(sum((x - mean) ** 2 for x in v) / len(v))
    count = "" if len(v) == len(values) else f" (n={len(v)})"
    if digits is None:
        return f"{mean:.4g} {pm} {std:.3g}{count}"
    return f"{mean:.{digits}f} {pm} {std:.{digits}f}{count}"
