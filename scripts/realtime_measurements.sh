#!/usr/bin/env bash
# The real-time and bridge figures of benchmarks/NOTES.md ("Real time and the bridge"), on the
# CPU: PointNav and PandaPush for 60 s each at 25 Hz, then the bridge's overhead on act. The
# machine's load is printed before each (other jobs on the cores change every number).
#   bash scripts/realtime_measurements.sh [OUT_DIR] [PANDA_PUSH_K] [NTHREAD]
# NTHREAD: the mujoco engine's threads (default: one per CPU core, os.cpu_count(), which
# ignores taskset: pass it when the run is pinned to fewer cores).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-benchmarks/cpu}
push_k=${2:-128}
threads=(); lat_threads=()
if [ -n "${3:-}" ]; then threads=(--engine-option "nthread=$3"); lat_threads=(--nthread "$3"); fi

echo "load: $(cat /proc/loadavg)"
mppi-gym run mppi_gym/PointNav-v0 --engine mujoco --realtime --rate 25 --duration 60 --seed 0 \
    "${threads[@]}" --json "$out/realtime_point_nav.json"
echo "load: $(cat /proc/loadavg)"
mppi-gym run mppi_gym/PandaPush-v0 --engine mujoco --samples "$push_k" --realtime --rate 25 \
    --duration 60 --seed 0 "${threads[@]}" --json "$out/realtime_panda_push.json"
echo "load: $(cat /proc/loadavg)"
python scripts/bridge_latency.py mppi_gym/PointNav-v0 --steps 300 "${lat_threads[@]}" \
    --json "$out/bridge_latency_point_nav.json"
echo "load: $(cat /proc/loadavg)"
python scripts/bridge_latency.py mppi_gym/PandaPush-v0 --samples "$push_k" --steps 300 \
    "${lat_threads[@]}" --json "$out/bridge_latency_panda_push.json"
echo "load: $(cat /proc/loadavg)"
