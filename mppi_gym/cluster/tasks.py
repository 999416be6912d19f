"""Whole jobs as Ray tasks on a :class:`~mppi_gym.cluster.ray_backend.Cluster`: one call each.

Where :meth:`Cluster.sweep` hands episodes to long-lived workers that keep what they built,
:func:`run_calls` is for jobs that build everything themselves and run long (a training run
per seed): each call is one Ray task holding ``cluster.options.cores`` CPUs (and a GPU where
the cluster gives its workers one), at most ``cluster.workers`` of them at a time. One call
that fails (its function raises, or its worker dies more often than Ray retries it) is handed
back as that error; the others run on. Ctrl-C cancels the running calls and raises on.

The function must be importable where the workers run (a module-level function of this
package: Ray sends it by name), and its arguments and result must pickle.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Sequence
from typing import Any

from mppi_gym.cluster.ray_backend import MAX_LOST, WAIT_S, Cluster

__all__ = ["run_calls"]


def run_calls(cluster: Cluster, fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]],
              on_done: Callable[[int, Any, BaseException | None], None]) -> None:
    """Run ``fn(*args)`` for every ``args`` of ``calls`` as Ray tasks on ``cluster``.

    ``on_done(i, result, error)`` is called once per call, as each ends (not in order):
    ``error`` None with ``fn``'s result, else the exception it raised (Ray's wrapper taken
    off) or the worker's loss, with ``result`` None.

    Raises:
        RuntimeError: ``cluster`` is not connected (outside its ``with``).
    """
    ray = cluster.ray
    if ray is None:
        raise RuntimeError("run_calls runs inside `with Cluster(...) as cluster:`")
    from ray.exceptions import RayTaskError

    # A worker that dies under a call (killed, node lost) is Ray's to retry; an exception
    # of the function itself is not retried: it would fail again the same way.
    remote = ray.remote(fn).options(num_cpus=cluster.options.cores,
                                    num_gpus=cluster.gpus_per_worker,
                                    max_retries=MAX_LOST - 1, retry_exceptions=False)
    todo = collections.deque(enumerate(calls))
    running: dict[Any, int] = {}
    try:
        while todo or running:
            while todo and len(running) < cluster.workers:
                i, args = todo.popleft()
                running[remote.remote(*args)] = i
            ready, _ = ray.wait(list(running), num_returns=1, timeout=WAIT_S)
            for ref in ready:
                i = running.pop(ref)
                try:
                    result = ray.get(ref)
                except RayTaskError as err:  # fn raised: hand back its own exception
                    cause = getattr(err, "cause", None)
                    on_done(i, None, cause if isinstance(cause, BaseException) else err)
                    continue
                except Exception as err:  # the worker was lost MAX_LOST times, or Ray's own
                    on_done(i, None, err)
                    continue
                on_done(i, result, None)
    except BaseException:
        for ref in running:  # Ctrl-C or on_done's error: stop the running work
            ray.cancel(ref, force=True)
        raise
