"""Live viewers of MPPI (issue 15 item 3): a web page (viser) or MuJoCo's desktop viewer.

``mppi-gym view ID`` serves the page (:class:`~mppi_gym.viewer.web.WebViewer`) and steps the
world (:class:`ViewSession`); ``mppi-gym run ID --realtime --viewer`` puts the page on the
real-time loop's hooks (:class:`RealtimeViewer`); ``view --desktop`` opens
``mujoco.viewer.launch_passive`` (:func:`~mppi_gym.viewer.desktop.run_desktop`).

This layer sits with the commands: it imports envs, agents, tasks and realtime, and nothing
below imports it. viser (the ``viewer`` extra) is imported only when a web viewer is made.
"""

from mppi_gym.viewer.controls import Controls, apply_weights, weight_fields
from mppi_gym.viewer.scene import PoseReader, Shape, scene_shapes
from mppi_gym.viewer.session import PlanRecord, RealtimeViewer, ViewSession
from mppi_gym.viewer.traces import PlanTraces, TraceSource, framepos_sensors

__all__ = ["Controls", "PlanRecord", "PlanTraces", "PoseReader", "RealtimeViewer", "Shape",
           "TraceSource", "ViewSession", "apply_weights", "framepos_sensors", "scene_shapes",
           "weight_fields"]
