"""Sweeps of episodes on a Ray cluster: ``mppi-gym eval``, ``compare`` and ``reproduce --ray``.

- :mod:`~mppi_gym.cluster.options`: the ``--ray`` options the three commands share, checked
  when they are parsed (no Ray needed for that).
- :mod:`~mppi_gym.cluster.ray_backend`: the backend: long-lived workers (Ray actors, one per
  GPU or per group of CPU cores) that each keep the world and agents they built, a sweep that
  hands them episodes and gives the results back in seed order, a worker that dies replaced.

Ray is an optional extra (``pip install 'mppi-gym[ray]'``), imported only when a sweep connects;
importing this package starts nothing and imports no Ray. The layer sits over the episode loop
(:mod:`mppi_gym.evaluation`) and under the commands' rooms (:mod:`mppi_gym.evaluate`,
:mod:`mppi_gym.paper`), which hand it what to build on a worker as a picklable workload.
"""
