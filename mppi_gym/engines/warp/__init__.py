"""The ``warp`` engine: MuJoCo Warp, K rollouts as K worlds, the horizon as one CUDA graph.

Modules:
    engine: :class:`WarpEngine`, its staged rollout and read-only state for profiling.
    horizon: one rollout's device buffers and launch sequence, captured as a CUDA graph on CUDA.
    batching: V model variants as one MuJoCo Warp model (per-world fields), edits uploaded in place.
    sizing: :func:`contact_buffer_sizes`, contact and constraint buffers that hold every contact.
    diagnostics: :class:`BufferUsage`, :class:`WarpOverflowError` and what an overflow message says.
    kernels: the engine's own kernels (start state in, each control step's outputs out).
    _mjw: the only importer of MuJoCo Warp internals; checks the installed version at import.

Needs the gpu extra (warp-lang, mujoco-warp); without it, importing this package raises an
ImportError that says how to install it.
"""

from __future__ import annotations

try:
    import mujoco_warp  # noqa: F401 - checked here so the error names the extra to install
    import warp  # noqa: F401
except ImportError as _err:  # the gpu extra is optional; say how to get it
    raise type(_err)(
        "the 'warp' engine needs warp-lang and mujoco-warp, which are not installed "
        f"({_err.name} is missing): pip install 'mppi_gym[gpu]'",
        name=_err.name,
    ) from _err

from mppi_gym.engines.warp import _mjw  # noqa: F401 - the version check, before anything uses it
from mppi_gym.engines.warp.diagnostics import BufferUsage, WarpOverflowError
from mppi_gym.engines.warp.engine import StageTimer, WarpEngine
from mppi_gym.engines.warp.sizing import contact_buffer_sizes

__all__ = ["BufferUsage", "StageTimer", "WarpEngine", "WarpOverflowError",
           "contact_buffer_sizes"]
