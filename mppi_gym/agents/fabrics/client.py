"""The fabrics planner process seen from the package's side: start, ask, stop.

fabrics lives in its own environment (see ``server.py`` beside this file for why), so the
planner runs as a child process of that environment's Python and answers JSON lines. A request
is a few hundred bytes each way through a pipe; its round trip is measured separately from
the planner's own solve time.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["ENV_VAR", "SERVER", "FabricsUnavailable", "PlannerProcess", "fabrics_python"]

ENV_VAR = "MPPI_GYM_FABRICS_PYTHON"
SERVER = Path(__file__).resolve().with_name("server.py")
# A checkout's default environment: <repo>/.venv-fabrics, made by scripts/fabrics_env.sh.
_DEFAULT_ENV = Path(__file__).resolve().parents[3] / ".venv-fabrics"


class FabricsUnavailable(RuntimeError):
    """No fabrics environment: the message says how to make one."""


def fabrics_python(python: str | os.PathLike[str] | None = None) -> Path:
    """The interpreter of the fabrics environment.

    Args:
        python: that interpreter; None: ``$MPPI_GYM_FABRICS_PYTHON``, else the checkout's
            ``.venv-fabrics/bin/python``.

    Raises:
        FabricsUnavailable: the interpreter does not exist.
    """
    if python is None:
        python = os.environ.get(ENV_VAR) or _DEFAULT_ENV / "bin" / "python"
    path = Path(python)
    if not path.is_file():
        raise FabricsUnavailable(
            f"no fabrics environment at {str(path)!r}: run `bash scripts/fabrics_env.sh` in the "
            f"repository (it makes .venv-fabrics), or set {ENV_VAR} to the Python of an "
            "environment with fabrics==0.10.0")
    return path


class PlannerProcess:
    """``server.py`` running under ``python``; :meth:`request` sends one object, returns one.

    The server's stderr (fabrics' warnings, tracebacks) goes to a log file whose last lines
    are quoted when the server fails.
    """

    def __init__(self, python: str | os.PathLike[str] | None = None) -> None:
        exe = fabrics_python(python)
        self._log = tempfile.NamedTemporaryFile(  # noqa: SIM115 - lives as long as the process
            "w+", prefix="fabrics-server-", suffix=".log", delete=False)
        self.log_path = Path(self._log.name)
        self._proc: subprocess.Popen[str] | None = subprocess.Popen(
            [str(exe), str(SERVER)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=self._log, text=True, bufsize=1)
        hello = self._read()
        if not hello.get("ok"):
            self.close()
            raise FabricsUnavailable(f"the fabrics server at {exe} refused to start: "
                                     f"{hello.get('error')}")
        self.version = str(hello.get("version"))
        # the fabrics environment: its Python and the versions that decide the planner's numbers
        self.environment = {"python": str(exe), "python_version": hello.get("python"),
                            "versions": hello.get("versions", {})}

    def request(self, message: dict[str, Any]) -> dict[str, Any]:
        """Send ``message``; its answer (``ok`` true), else RuntimeError with the error."""
        if self._proc is None or self._proc.stdin is None:
            raise RuntimeError("the fabrics planner process is closed")
        try:
            self._proc.stdin.write(json.dumps(message) + "\n")
            self._proc.stdin.flush()
        except BrokenPipeError as err:
            raise RuntimeError(f"the fabrics planner process died{self._tail()}") from err
        answer = self._read()
        if not answer.get("ok"):
            raise RuntimeError(f"fabrics planner: {answer.get('error')} (op "
                               f"{message.get('op')!r}; log {self.log_path})")
        return answer

    def _read(self) -> dict[str, Any]:
        assert self._proc is not None and self._proc.stdout is not None
        line = self._proc.stdout.readline()
        if not line:
            code = self._proc.poll()
            raise RuntimeError(f"the fabrics planner process ended (exit status {code})"
                               f"{self._tail()}")
        answer: dict[str, Any] = json.loads(line)
        return answer

    def _tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text().splitlines()[-lines:]
        except OSError:
            return ""
        return ":\n" + "\n".join(text) if text else ""

    def close(self) -> None:
        """Stop the process (closing its stdin ends its loop) and remove the log."""
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.stdin is not None:
                proc.stdin.close()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        self._log.close()
        self.log_path.unlink(missing_ok=True)

    def __del__(self) -> None:
        if getattr(self, "_proc", None) is not None:
            self.close()
