"""Real time and the bridge (issue 15).

:class:`RealtimeLoop` steps a Gymnasium world in wall-clock time while a :class:`Planner` plans
in its own thread at a fixed rate (``mppi-gym run ID --realtime``); :mod:`mppi_gym.realtime.server`
and :mod:`mppi_gym.realtime.client` put the planner behind ZeroMQ for any robot process
(``mppi-gym serve ID``; needs the ``realtime`` extra, pyzmq), with the message schema of
:mod:`mppi_gym.realtime.schema`.
"""

from mppi_gym.realtime.loop import PlanEvent, RealtimeLoop, StepEvent
from mppi_gym.realtime.planners import AgentPlanner, Plan, Planner, RealtimeSettings
from mppi_gym.realtime.stats import EpisodeRecord, summarize_realtime

__all__ = ["AgentPlanner", "EpisodeRecord", "Plan", "PlanEvent", "Planner", "RealtimeLoop",
           "RealtimeSettings", "StepEvent", "summarize_realtime"]
