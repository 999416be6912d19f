"""MPPI with a physics simulator as the dynamics model (the paper's Algorithm 1).

One control step::

    V = clip(U + E)                                   (K, T, nu), E drawn once
    traj = engine.rollout(state, V)                   (K, T, ...)
    S_k = sum_t gamma^t C(x_{t+1,k}, v_{t,k})         (K,)  x_{t+1}: the state v_t produced
    w_k = exp(-(S_k - min S) / beta) / eta            eta = sum of the unnormalised weights
    beta <- 0.9 beta if eta > eta_max; 1.2 beta if eta < eta_min
    U* = sum_k w_k V_k;  apply u*_0;  U <- [u*_1, ..., u*_{T-1}, u*_{T-1}]

The planner lives in :mod:`mppi_gym.planners` (:class:`~mppi_gym.planners.MPPI` on the
:class:`~mppi_gym.planners.SamplingPlanner` base, the formulas in
:mod:`mppi_gym.planners.formulas`); :class:`MPPIAgent` is it under the agent's name.
"""

from __future__ import annotations

from mppi_gym.planners.mppi import MPPI
from mppi_gym.planners.plan import PlanDiagnostics, WarmStart
from mppi_gym.settings import MPPIConfig

# The formulas and the jitted update are mppi_gym.planners' (formulas, jit); agents.formulas
# keeps their old import path.
__all__ = ["MPPIAgent", "MPPIConfig", "PlanDiagnostics", "WarmStart"]


class MPPIAgent(MPPI):
    """MPPI on a batched, domain-randomized copy of a task's MuJoCo model: the paper's
    planner, :class:`mppi_gym.planners.MPPI`, under the name agents, scripts and the commands
    use. See :class:`~mppi_gym.planners.SamplingPlanner` for the arguments."""
