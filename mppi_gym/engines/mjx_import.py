"""``mujoco.mjx``, imported with whatever it prints on import sent to stderr.

Where warp is not installed, ``mujoco.mjx`` prints "Failed to import warp: ..." (and the same
for mujoco_warp) with ``print``, i.e. to stdout; a command's stdout holds only its result
(``mppi-gym eval --json`` is read by pipelines), so every module that needs MJX (the ``mjx``
engine, the Brax env, and through it Brax, which imports MJX too) imports it from here. The
redirection lasts only for the first import, which is the only one that runs MJX's module code.
"""

from __future__ import annotations

import contextlib
import sys

with contextlib.redirect_stdout(sys.stderr):
    from mujoco import mjx

__all__ = ["mjx"]
