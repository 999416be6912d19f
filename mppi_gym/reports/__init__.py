"""Where a number was measured and how it is kept: the JSON documents every command writes.

- :mod:`~mppi_gym.reports.provenance`: the machine, the packages and the time
  (:func:`~mppi_gym.reports.provenance.machine_info`).
- :mod:`~mppi_gym.reports.report`: JSON reports, written once or rewritten after every row,
  the checks of an output path, and ``mean ± std`` for tables.

A low layer: it imports no other part of ``mppi_gym``, so every command can write through it.
"""
