#!/usr/bin/env bash
# The device round of 2026-12-22 (issues 32-34), one phase per device call, each process alone
# on the card, outputs under $OUT (the JSON is copied into benchmarks/ afterwards):
#   A: episodes per minute with E = 1, 4, 8 episodes per MuJoCo Warp graph (PandaPush,
#      MobilePickPlace, K 1024), then the GPU latency table with its floor;
#   B: every planner on PandaPush (sequential) and MobilePickPlace (10 episodes per call) at
#      K 1024, then paper experiment 5's K 1024 object rows C0-E2 on 4.2;
#   C: A's episodes per minute again, the E worlds stepped on threads.
# Everything under $OUT is packed into one $OUT/round.tgz at the end (a call returns at most
# eight files, none deeper than its folder limit: phase B's first call lost most of its runs).
# Usage (on the device, site unpacked): PHASE=A bash benchmarks/scale/scripts/device_round_2026-12-22.sh
set -u
. "$(dirname "$0")/round_steps.sh"
mkdir -p "$OUT/scale" "$OUT/latency" "$OUT/planners" "$OUT/paper"
case "${PHASE:-A}" in
A|C)
  for task in PandaPush MobilePickPlace; do
    run 230 "batch_$task" python scripts/batch_episodes.py --env "mppi_gym/$task-v0" \
      --engine warp --samples 1024 --sizes 1,4,8 --episodes 16 --seed 9100 \
      --out "$OUT/scale/batch_episodes_${task}_warp_k1024.json"
  done
  [ "${PHASE:-A}" = A ] && run 600 latency python -m mppi_gym.cli bench --table \
    --engines warp --ks 256,1024,4096 --table-seconds 2 --json "$OUT/latency/gpu_warp.json"
  ;;
B)
  run 200 planners_PandaPush python scripts/planner_sweep.py --tasks PandaPush \
    --engine warp --samples 1024 --out "$OUT/planners"
  run 300 planners_MobilePickPlace python scripts/planner_sweep.py --tasks MobilePickPlace \
    --engine warp --samples 1024 --batch-episodes 10 --out "$OUT/planners"
  rows=$(printf '5_objects_%s,' C0 C1 C2 D0 D1 D2 E0 E1 E2)
  run 600 objects python -m mppi_gym.cli reproduce --engine warp --samples 1024 \
    --only "${rows%,}" --out "$OUT/paper"
  ;;
esac
pack
