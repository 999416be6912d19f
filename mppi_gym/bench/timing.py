"""Repeated wall-clock timing and a host/device memory probe.

Times are milliseconds of ``time.perf_counter``; the timed function must itself wait for its
results (block on device arrays), or the numbers measure only the launch.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import jax
import numpy as np


def stats_ms(times_ms: Sequence[float], prefix: str = "") -> dict[str, Any]:
    """Median, 10th and 90th percentile and minimum of ``times_ms`` (n,), and n.

    Keys are ``{prefix}median_ms``, ``{prefix}p10_ms``, ``{prefix}p90_ms``, ``{prefix}min_ms``
    and ``{prefix}repeats``.
    """
    arr = np.asarray(times_ms, dtype=float)
    if arr.size == 0:
        raise ValueError("no times to summarise: repeats must be >= 1")
    return {f"{prefix}median_ms": float(np.median(arr)),
            f"{prefix}p10_ms": float(np.percentile(arr, 10)),
            f"{prefix}p90_ms": float(np.percentile(arr, 90)),
            f"{prefix}min_ms": float(arr.min()),
            f"{prefix}repeats": int(arr.size)}


def time_calls(fn: Callable[[], Any], repeats: int) -> list[float]:
    """Milliseconds of each of ``repeats`` calls of ``fn``."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - start))
    return times


def timed(fn: Callable[[], Any], repeats: int) -> dict[str, Any]:
    """:func:`stats_ms` of ``repeats`` calls of ``fn``."""
    return stats_ms(time_calls(fn, repeats))


# --------------------------------------------------------------------------- memory


def rss_bytes() -> int:
    """This process's resident set size (Linux ``/proc``; 0 where that is missing)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return 0


def jax_bytes() -> dict[str, int]:
    """JAX's first device's ``bytes_in_use`` and ``peak_bytes_in_use`` (empty on a CPU)."""
    stats = jax.devices()[0].memory_stats() or {}
    return {k: int(v) for k, v in stats.items() if k in ("bytes_in_use", "peak_bytes_in_use")}


def warp_bytes() -> int | None:
    """Bytes in use on Warp's first CUDA device; None without Warp or a CUDA device."""
    if importlib.util.find_spec("warp") is None:
        return None
    import warp as wp

    wp.init()
    if wp.get_cuda_device_count() == 0:
        return None
    dev = wp.get_device("cuda:0")
    if wp.is_mempool_enabled(dev):
        return int(wp.get_mempool_used_mem_current(dev))
    # Without Warp's pool only the whole card's use is known, other processes' included.
    return int(dev.total_memory - dev.free_memory)


@contextlib.contextmanager
def memory_probe(row: dict[str, Any]) -> Iterator[None]:
    """Record what the block adds to host RSS and device memory into ``row["memory"]``.

    Keys: ``host_rss_delta_bytes``; with a GPU also ``jax_device_delta_bytes``,
    ``jax_device_peak_bytes`` and ``warp_device_delta_bytes``. Written even when the block
    raises, so a failed build still says how far memory grew.
    """
    # The device probes first: the first one imports and initialises Warp, which is not what
    # the block adds to host memory.
    jax0, warp0 = jax_bytes(), warp_bytes()
    rss0 = rss_bytes()
    try:
        yield
    finally:
        mem: dict[str, Any] = {"host_rss_delta_bytes": rss_bytes() - rss0}
        jax1 = jax_bytes()
        if "bytes_in_use" in jax1:
            mem["jax_device_delta_bytes"] = jax1["bytes_in_use"] - jax0.get("bytes_in_use", 0)
            mem["jax_device_peak_bytes"] = jax1.get("peak_bytes_in_use")
        warp1 = warp_bytes()
        if warp1 is not None and warp0 is not None:
            mem["warp_device_delta_bytes"] = warp1 - warp0
        row["memory"] = mem


def close_row(row: dict[str, Any], err: BaseException | None, *things: Any) -> None:
    """The end of one measured row: ``err`` (the exception that stopped it, if any) goes into
    the row as ``error`` and ``traceback`` (one failing row must not cost the others), then
    every one of ``things`` that was built (not None) is closed."""
    if err is not None:
        row["error"] = f"{type(err).__name__}: {err}"
        row["traceback"] = "".join(traceback.format_exception(err, limit=6))
    for thing in things:
        if thing is not None:
            thing.close()
