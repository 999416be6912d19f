#!/usr/bin/env python
"""The paper's tables reproduced by one command (the same as ``mppi-gym reproduce``).

    python scripts/reproduce_paper.py                 # every row missing, this machine's engine
    python scripts/reproduce_paper.py --engine warp   # on a GPU: the _warp runs
    python scripts/reproduce_paper.py --quick --only 1_point_nav
    python scripts/reproduce_paper.py --report        # only the tables, from the runs there

Writes ``benchmarks/paper/runs/<row>_<engine>.json`` (resumable), ``results.json`` and
``RESULTS.md``; see ``mppi_gym.paper.reproduce``.
"""

import sys

from mppi_gym.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["reproduce", *sys.argv[1:]]))
