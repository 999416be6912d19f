"""mppi_gym: MPPI with a parallel MuJoCo simulator as the dynamics model.

Importing the package registers every task id with Gymnasium and does nothing heavier::

    import gymnasium as gym
    import mppi_gym

    env = gym.make("mppi_gym/PointNav-v0")      # the world
    agent = mppi_gym.make_agent(env)             # MPPI on the world's task

Layers, each importing only those below it: ``settings`` (typed settings), ``engines``
(rollouts), ``tasks`` (model + cost + episodes), ``agents`` (MPPI, RL baselines), ``envs``
(the Gymnasium world and the registry), ``bench`` and ``cli`` (commands).
"""

from mppi_gym.envs.registry import TASKS, make_agent, make_task, register_tasks

__version__ = "0.1.0"

register_tasks()

__all__ = ["TASKS", "__version__", "make_agent", "make_task"]
