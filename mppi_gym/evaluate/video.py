"""Videos of evaluation episodes: MuJoCo's offscreen GL chosen before the first frame, MP4s
written with imageio-ffmpeg.

MuJoCo picks its GL backend from ``MUJOCO_GL``. Gymnasium's renderer (the world's
``render_mode="rgb_array"``) reads the variable when it makes its first GL context, not at
``import mujoco``, so a command may set it any time before its first frame, in its own process:
:func:`prepare_offscreen_gl` does that where the user has not (glfw with a display, else EGL
on a machine with an NVIDIA GPU, else OSMesa, Debian's ``libosmesa6``), and
:func:`check_rendering` renders one frame so that a missing library fails before any episode.
A user's own ``MUJOCO_GL`` is always kept.

OSMesa renders in software: :func:`render_frame` turns shadows and reflections off there, which
makes a frame about ten times faster on a CPU. :func:`release_renderer` lets the closed GL
contexts go while Python still runs (MuJoCo's OSMesa context frees itself again when collected,
which fails noisily at interpreter exit).
"""

from __future__ import annotations

import ctypes.util
import importlib
import os
import warnings
from collections.abc import MutableMapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Mp4Writer", "check_rendering", "prepare_offscreen_gl", "release_renderer",
           "render_frame"]


def prepare_offscreen_gl(environ: MutableMapping[str, str] | None = None) -> str:
    """Set ``MUJOCO_GL`` (and for OSMesa ``PYOPENGL_PLATFORM``) in ``environ`` (default: this
    process's) where unset; returns the backend. ValueError when no backend is there."""
    env = os.environ if environ is None else environ
    if env.get("MUJOCO_GL"):
        return env["MUJOCO_GL"]
    if env.get("DISPLAY"):
        backend = "glfw"
    elif os.path.exists("/dev/nvidiactl") and ctypes.util.find_library("EGL"):
        backend = "egl"
    elif ctypes.util.find_library("OSMesa"):
        backend = "osmesa"
    elif ctypes.util.find_library("EGL"):
        backend = "egl"
    else:
        raise ValueError("--video needs an offscreen OpenGL: on a CPU machine install OSMesa "
                         "(apt-get install libosmesa6), on a GPU machine EGL; or set MUJOCO_GL")
    env["MUJOCO_GL"] = backend
    if backend == "osmesa":
        env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    elif backend == "egl":
        env.setdefault("PYOPENGL_PLATFORM", "egl")
    return backend


def render_frame(env: Any) -> np.ndarray:
    """(H, W, 3) uint8: the world ``env`` (``render_mode="rgb_array"``) as it is now; without
    shadows and reflections under OSMesa."""
    renderer = getattr(env.unwrapped, "mujoco_renderer", None)
    if os.environ.get("MUJOCO_GL") == "osmesa" and hasattr(renderer, "_get_viewer"):
        import mujoco

        flags = renderer._get_viewer("rgb_array").scn.flags  # type: ignore[union-attr]
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    return np.asarray(env.render(), dtype=np.uint8)


def release_renderer(env: Any) -> None:
    """After ``env.close()``: drop the world's closed viewers (see the module's docstring)."""
    renderer = getattr(env.unwrapped, "mujoco_renderer", None)
    if renderer is not None and hasattr(renderer, "_viewers"):
        renderer._viewers, renderer.viewer = {}, None


def check_rendering(env: Any, seed: int) -> tuple[int, int]:
    """Render the world ``env`` (made with ``render_mode="rgb_array"``) once after
    ``reset(seed=seed)``; returns the frame's (height, width). A ValueError says why not."""
    backend = os.environ.get("MUJOCO_GL", "(unset)")
    try:
        if backend in ("osmesa", "egl", "glfw"):
            # PyOpenGL keeps the frames of its first import alive; imported here, they do not
            # hold the world's viewer (see release_renderer).
            importlib.import_module(f"mujoco.{backend}")
        env.reset(seed=seed)
        frame = render_frame(env)
    except Exception as err:  # GL libraries fail in many ways (ImportError, RuntimeError, ...)
        raise ValueError(f"offscreen rendering failed with MUJOCO_GL={backend}: "
                         f"{type(err).__name__}: {err}; on a CPU machine install libosmesa6 and "
                         "set MUJOCO_GL=osmesa, on a GPU machine MUJOCO_GL=egl") from None
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"the world rendered a frame of shape {frame.shape}, not (H, W, 3)")
    return int(frame.shape[0]), int(frame.shape[1])


class Mp4Writer:
    """An H.264 MP4 at ``path``, written frame by frame (frames (H, W, 3) uint8, all one size;
    an odd width or height is padded to an even one, as the yuv420p format needs)."""

    def __init__(self, path: str | os.PathLike[str], fps: float) -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.frames = 0
        self._writer = imageio.get_writer(str(self.path), format="FFMPEG", fps=fps,
                                          codec="libx264", pixelformat="yuv420p",
                                          macro_block_size=1)

    def append(self, frame: np.ndarray) -> None:
        """Add one (H, W, 3) uint8 frame."""
        frame = np.asarray(frame, dtype=np.uint8)
        h, w = frame.shape[:2]
        if h % 2 or w % 2:
            frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
        with warnings.catch_warnings():
            # The first frame starts ffmpeg: a fork followed at once by exec, which JAX's
            # warning about forking a multithreaded process does not concern.
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called",
                                    category=RuntimeWarning)
            self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> Path:
        self._writer.close()
        return self.path
