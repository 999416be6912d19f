"""Engine speed behind ``mppi-gym bench``, ``profile`` and ``soak``.

- :mod:`~mppi_gym.bench.timing`: repeated timing and a memory probe.
- :mod:`~mppi_gym.bench.equivalence`: does an engine match the ``mujoco`` reference?
- :mod:`~mppi_gym.bench.scenes`: the capsule-arm push scene and scenes from MJCF files.
- :mod:`~mppi_gym.bench.variants`: an engine and its settings as one benchmark row.
- :mod:`~mppi_gym.bench.rollouts`, :mod:`~mppi_gym.bench.agents`: the two benchmarks, and
  :mod:`~mppi_gym.bench.tables` their lines and closing table.
- :mod:`~mppi_gym.bench.commands`: the ``bench`` subcommand; :mod:`~mppi_gym.bench.profile`
  and :mod:`~mppi_gym.bench.soak` the other two.

It sits beside :mod:`mppi_gym.evaluate` and :mod:`mppi_gym.paper`, over the worlds, planners
and engines, and writes its JSON through :mod:`mppi_gym.reports`. Importing it is light; each
module imports what it needs.
"""
