#!/usr/bin/env bash
# The real-time and bridge figures of issue 15 in benchmarks/NOTES.md and the README, on the
# CPU: PointNav (K 160) and PandaPush (K 192, the planner's copy at one 0.04 s step per
# control step and a 33 ms rollout budget) for 60 s each at 25 Hz from seeds 0 and 100, then
# the bridge's overhead on act. The machine's load is printed before each (other jobs on the
# cores change every number).
#   bash scripts/realtime_measurements.sh [OUT_DIR] [NTHREAD]
# NTHREAD: the mujoco engine's threads (default: one per CPU core, os.cpu_count(), which
# ignores taskset: pass it when the run is pinned to fewer cores).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-benchmarks/cpu}
threads=(); lat_threads=()
if [ -n "${2:-}" ]; then threads=(--engine-option "nthread=$2"); lat_threads=(--nthread "$2"); fi
load() { echo "load: $(cat /proc/loadavg)"; }

load
mppi-gym run mppi_gym/PointNav-v0 --engine mujoco --samples 160 --realtime --rate 25 \
    --duration 60 --seed 0 "${threads[@]}" --json "$out/realtime_point_nav_k160.json"
for seed in 0 100; do
    suffix=$([ "$seed" = 0 ] || echo "_seed$seed")
    load
    mppi-gym run mppi_gym/PandaPush-v0 --engine mujoco --samples 192 --realtime --rate 25 \
        --planner-option substeps=1 --engine-option budget_ms=33 --engine-option chunks=12 \
        --duration 60 --seed "$seed" "${threads[@]}" \
        --json "$out/realtime_panda_push_k192_budget33$suffix.json"
done
load
python scripts/bridge_latency.py mppi_gym/PointNav-v0 --samples 160 --steps 300 \
    "${lat_threads[@]}" --json "$out/bridge_latency_point_nav_k160.json"
load
python scripts/bridge_latency.py mppi_gym/PandaPush-v0 --samples 64 --steps 300 \
    "${lat_threads[@]}" --json "$out/bridge_latency_panda_push_k64.json"
load
