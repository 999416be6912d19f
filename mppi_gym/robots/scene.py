"""Putting a robot into a task's scene."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco

__all__ = ["attach_robot"]

# Options attach_robot() takes from the robot where the scene leaves MuJoCo's default.
_INHERITED_OPTIONS = ("timestep", "integrator", "impratio")


def attach_robot(
    scene: mujoco.MjSpec,
    robot: mujoco.MjSpec,
    *,
    prefix: str = "robot/",
    pos: Sequence[float] = (0.0, 0.0, 0.0),
    quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    inherit_options: bool = True,
) -> mujoco.MjsFrame:
    """Attach ``robot`` into ``scene`` at a new world frame; returns that frame.

    Args:
        scene: the task's spec; modified in place.
        robot: from `panda_spec` or `load_urdf`. It is attached by reference: compile the scene,
            not the robot, afterwards (MuJoCo refuses the latter).
        prefix: prepended to every name of the robot (non-empty: MuJoCo cannot save a model whose
            attached names are unprefixed).
        pos: (3,) robot base position in the world [m].
        quat: (4,) robot base orientation (w, x, y, z).
        inherit_options: where ``scene`` leaves ``timestep``, ``integrator`` or ``impratio`` at
            MuJoCo's default, take the robot's (the rest stay the scene's). ``attach`` itself
            keeps the parent's options, and the robot's servo gains assume its implicit
            integrator and step.
    """
    if not prefix:
        raise ValueError("prefix must be non-empty, e.g. 'panda/'")
    if inherit_options:
        default = mujoco.MjSpec().option
        for name in _INHERITED_OPTIONS:
            if getattr(scene.option, name) == getattr(default, name):
                setattr(scene.option, name, getattr(robot.option, name))
            else:
                # The scene's value wins either way; matching it spares MuJoCo's conflict warning.
                setattr(robot.option, name, getattr(scene.option, name))
    frame = scene.worldbody.add_frame(pos=list(pos), quat=list(quat))
    scene.attach(robot, prefix=prefix, frame=frame)
    return frame
