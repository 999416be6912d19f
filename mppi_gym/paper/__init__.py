"""The paper's tables, reproduced: ``mppi-gym reproduce``.

- :mod:`~mppi_gym.paper.rows`: the experiments as data, one row per row of the paper's tables.
- :mod:`~mppi_gym.paper.runs`: a row's exact settings and its run file, checked or imported.
- :mod:`~mppi_gym.paper.execute`: making a row's run through the one evaluation loop.
- :mod:`~mppi_gym.paper.results`: ``results.json`` and ``RESULTS.md`` from the runs.
- :mod:`~mppi_gym.paper.reproduce`: the command.

It sits over the worlds and agents (:mod:`mppi_gym.envs`, :mod:`mppi_gym.agents`) and writes
through :mod:`mppi_gym.reports`; only the CLI imports it.
"""
