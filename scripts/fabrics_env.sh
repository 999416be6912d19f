#!/usr/bin/env bash
# The optimization-fabrics environment, apart from the package's own: PyPI fabrics 0.10.0 pins
# numpy<2 (and pytest==6.2.5 as a run-time dependency), the package needs numpy 2 (jax 0.10).
# fabrics runs there as a planner process (mppi_gym/agents/fabrics/server.py) that
# mppi_gym.agents.fabrics.FabricsAgent starts; nothing of mppi_gym is installed in it.
#
#   bash scripts/fabrics_env.sh [DIR]     # DIR: .venv-fabrics; a relative DIR is from the repo root
#
# About 1.5 minutes on a 2-core machine with a warm pip cache (evdev, a pynput dependency,
# builds from source). The pins are the versions the committed benchmarks/fabrics/ runs used.
set -euo pipefail
cd "$(dirname "$0")/.."
DIR="${1:-.venv-fabrics}"
python3 -m venv "$DIR"
"$DIR/bin/python" -m pip install -q --upgrade pip
"$DIR/bin/python" -m pip install -q "fabrics==0.10.0" "numpy==1.26.4" "casadi==3.8.2" \
    "forwardkinematics==1.2.3" "mpscenes==0.4.6"
"$DIR/bin/python" -c "import fabrics.planner.parameterized_planner, numpy; print('fabrics env ready:', '$DIR', 'numpy', numpy.__version__)"
