"""The ``--ray`` options of ``mppi-gym eval``, ``compare`` and ``reproduce``, declared once.

    --ray [ADDRESS]     run the episodes on Ray workers: no ADDRESS starts a local Ray instance
                        sized to this machine; ``auto`` joins the cluster this machine is part
                        of (``ray start``), ``ray://HOST:PORT`` one through Ray Client, and
                        ``HOST:PORT`` the head's GCS address
    --ray-workers N     workers (default: one per GPU, or one per --ray-cores CPU cores)
    --ray-cores C       CPU cores per worker (default 1); the mujoco engine's planner threads
    --ray-timeout S     seconds to wait for an address to answer (default 30)

Every value is checked here, when the command line is parsed: a bad one is argparse's one-line
error (exit status 2) naming it, before Ray is imported or anything is built.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any

from mppi_gym.settings.arguments import positive_float, positive_int

__all__ = ["LOCAL", "ClusterOptions", "add_ray_arguments", "cluster_options", "ray_address"]

LOCAL = "local"  # --ray without an address: start Ray on this machine
ADDRESS_FORMS = "auto, ray://HOST:PORT or HOST:PORT (or nothing, for a local instance)"


@dataclasses.dataclass(frozen=True)
class ClusterOptions:
    """Where a sweep runs and how its workers are sized.

    Attributes:
        address: :data:`LOCAL`, ``auto``, ``ray://HOST:PORT`` or ``HOST:PORT``.
        workers: number of workers; None: as many as the cluster has room for (one per GPU
            for a GPU engine on a cluster with GPUs, else CPUs // ``cores``).
        cores: CPU cores reserved per worker (on the mujoco engine, its planner threads).
        timeout_s: how long an address may take to answer before the sweep gives up.
    """

    address: str = LOCAL
    workers: int | None = None
    cores: int = 1
    timeout_s: float = 30.0

    def __post_init__(self) -> None:
        try:
            ray_address(self.address)
        except argparse.ArgumentTypeError as err:
            raise ValueError(f"address: {err}") from None
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            raise ValueError(f"workers must be a positive integer, got {self.workers!r}")
        if not isinstance(self.cores, int) or self.cores < 1:
            raise ValueError(f"cores per worker must be a positive integer, got {self.cores!r}")
        if not (isinstance(self.timeout_s, int | float) and math.isfinite(self.timeout_s)
                and self.timeout_s > 0):
            raise ValueError(f"timeout must be a positive number of seconds, got "
                             f"{self.timeout_s!r}")


def ray_address(text: str) -> str:
    """An argparse type: ``--ray``'s address, checked for its form (not yet for an answer)."""
    if text in (LOCAL, "auto"):
        return text
    rest = text.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if sep and host and port.isdigit() and 0 < int(port) < 65536 and "/" not in rest:
        return text
    raise argparse.ArgumentTypeError(f"expected {ADDRESS_FORMS}, got {text!r}")


def add_ray_arguments(parser: argparse.ArgumentParser, jobs: str = "episodes") -> None:
    """Add ``--ray``, ``--ray-workers``, ``--ray-cores`` and ``--ray-timeout`` to ``parser``;
    ``jobs`` names what runs on the workers in the help (``scripts/train_sb3.py``: seeds)."""
    group = parser.add_argument_group(f"cluster ({jobs} as tasks on Ray workers)")
    group.add_argument("--ray", nargs="?", const=LOCAL, default=None, type=ray_address,
                       metavar="ADDRESS",
                       help=f"run the {jobs} on Ray workers: no ADDRESS starts Ray on this "
                            "machine; auto joins the cluster started with `ray start`, "
                            "ray://HOST:PORT one through Ray Client")
    group.add_argument("--ray-workers", type=positive_int, default=None, metavar="N",
                       help="workers (default: one per GPU, else one per --ray-cores cores)")
    group.add_argument("--ray-cores", type=positive_int, default=None, metavar="C",
                       help="CPU cores per worker (default 1); the mujoco engine's threads")
    group.add_argument("--ray-timeout", type=positive_float, default=None, metavar="S",
                       help="seconds an address may take to answer (default 30)")


def cluster_options(args: argparse.Namespace) -> ClusterOptions | None:
    """The parsed ``--ray`` options as :class:`ClusterOptions`, None without ``--ray``.

    Raises:
        SystemExit: ``error: ...`` for a ``--ray-*`` option given without ``--ray``.
    """
    extra = {name: getattr(args, name, None) for name in
             ("ray_workers", "ray_cores", "ray_timeout")}
    if getattr(args, "ray", None) is None:
        given = [f"--{k.replace('_', '-')} {v}" for k, v in extra.items() if v is not None]
        if given:
            raise SystemExit(f"error: {', '.join(given)} sets the Ray workers; add --ray "
                             "[ADDRESS] to run on them")
        return None
    fields: dict[str, Any] = {"address": args.ray, "workers": extra["ray_workers"]}
    if extra["ray_cores"] is not None:
        fields["cores"] = extra["ray_cores"]
    if extra["ray_timeout"] is not None:
        fields["timeout_s"] = extra["ray_timeout"]
    return ClusterOptions(**fields)
