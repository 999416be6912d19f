"""Where a number was measured: the machine, its card and the package versions.

:func:`machine_info` is the one record every report of the package carries (``mppi-gym run``,
``mppi-gym bench``, the scripts), so that two numbers can be told apart by where they came from.
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
from importlib import metadata
from typing import Any

# The distributions whose versions decide a measured number (engines, JAX, the env API).
PACKAGES = ("mujoco", "mujoco-mjx", "mujoco-warp", "warp-lang", "jax", "jaxlib", "numpy",
            "gymnasium")


def now_utc() -> str:
    """The current UTC time, ISO 8601 to the second, e.g. ``2026-12-13T05:54:25+00:00``."""
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def cpu_name() -> str:
    """The host CPU's model name (``/proc/cpuinfo``), else what :mod:`platform` says."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def gpu_name() -> str | None:
    """The first CUDA card as ``"name, driver"`` from nvidia-smi, or None without one."""
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version",
                              "--format=csv,noheader"], capture_output=True, text=True,
                             timeout=20, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    lines = out.strip().splitlines()
    return lines[0].strip() if lines else None


def package_versions(packages: tuple[str, ...] = PACKAGES) -> dict[str, str | None]:
    """``distribution -> version``; None for one that is not installed."""
    out: dict[str, str | None] = {}
    for name in packages:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def machine_info() -> dict[str, Any]:
    """Where a number was measured.

    Returns:
        ``cpu`` (model name), ``cores`` (logical CPUs), ``gpu`` (``"name, driver"`` or None),
        ``platform``, ``python`` (version) and ``versions`` (see :data:`PACKAGES`).
    """
    return {"cpu": cpu_name(), "cores": os.cpu_count(), "gpu": gpu_name(),
            "platform": platform.platform(), "python": sys.version.split()[0],
            "versions": package_versions()}
