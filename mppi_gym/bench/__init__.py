"""Engine benchmarks behind ``mppi-gym bench``, and the provenance every report carries.

- :mod:`~mppi_gym.bench.provenance`: where a number was measured (:func:`machine_info`).
- :mod:`~mppi_gym.bench.report`: JSON reports, written once or rewritten after every row.
- :mod:`~mppi_gym.bench.timing`: repeated timing and a memory probe.
- :mod:`~mppi_gym.bench.equivalence`: does an engine match the ``mujoco`` reference?
- :mod:`~mppi_gym.bench.scenes`: the capsule-arm push scene and scenes from MJCF files.
- :mod:`~mppi_gym.bench.rollouts`, :mod:`~mppi_gym.bench.agents`: the two benchmarks.
- :mod:`~mppi_gym.bench.commands`: the ``bench`` subcommand.
- :mod:`~mppi_gym.bench.eval`: ``eval`` and ``compare`` (with ``eval_trace``, the per-step
  recorder, ``eval_plots`` and ``eval_video``).

This package sits on top: it may import every other part of ``mppi_gym``, nothing below it
imports it (except the CLI and the reports that take its provenance). Importing it is light;
each module imports what it needs.
"""
