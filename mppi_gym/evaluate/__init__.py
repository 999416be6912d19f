"""Agents on a task with a report, plots and videos: ``mppi-gym eval`` and ``compare``.

- :mod:`~mppi_gym.evaluate.loading`: agents from a spec (a planner, random, sb3:PATH, brax:PATH).
- :mod:`~mppi_gym.evaluate.commands`: the two commands and their report.
- :mod:`~mppi_gym.evaluate.trace`: the per-step recorder; :mod:`~mppi_gym.evaluate.plots` and
  :mod:`~mppi_gym.evaluate.video` draw what it recorded.

It sits over the worlds and agents (:mod:`mppi_gym.envs`, :mod:`mppi_gym.agents`) and the
episode loop (:mod:`mppi_gym.evaluation`), and writes through :mod:`mppi_gym.reports`.
"""
