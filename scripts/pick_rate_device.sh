#!/usr/bin/env bash
# MobilePickPlace at K 1024 on a GPU (issue 12): how fast one MPPI iteration can be made without
# losing the task. One process at a time (act times are the point), on the seeds of the
# committed 10/10 run (1000-1009), each variant a full 10-episode run:
#   base  the task's settings (the committed run: 34 ms act, 10/10)
#   it5   the warp solver fixed at 5 iterations, no conditional graph loop (PandaPush's setting)
#   it4   the same at 4
#   sub1  one planner physics step per control step (half the steps of a rollout)
#   t8    horizon 8 instead of 12
# Before the runs, `mppi-gym profile` splits the act of the base and the solver variants.
# Usage: scripts/pick_rate_device.sh OUT_DIR [VARIANT ...] (default: all, in the order above)
# Writes OUT_DIR/profile_mobile_pick_place_variants.json, OUT_DIR/mobile_pick_place_warp_k1024_<variant>.json
# and OUT_DIR/pick_rate.log (each run's summary lines); the runs' own logs go to LOGS (default
# /tmp/pick_rate_logs), since a device call returns only a few files. RUN_LIMIT seconds per run
# (default 150). Packages: as scripts/mobile_device.sh (the Brax site and the warp site).
set -u
out=${1:?usage: scripts/pick_rate_device.sh OUT_DIR [VARIANT ...]}; shift
variants=${*:-base it5 it4 sub1 t8}
declare -A opts=([base]="" [t8]="--horizon 8" [sub1]="--planner-option substeps=1"
                [it5]="--engine-option iterations=5 --engine-option graph_conditional=0"
                [it4]="--engine-option iterations=4 --engine-option graph_conditional=0")
logs=${LOGS:-/tmp/pick_rate_logs}
mkdir -p "$out" "$logs"
log="$out/pick_rate.log"
timeout -k 5 "${PROFILE_LIMIT:-150}" python -m mppi_gym.cli profile --env mppi_gym/MobilePickPlace-v0 \
  --k 1024 --agent --no-sections --variant it5:iterations=5,graph_conditional=0 \
  --variant it4:iterations=4,graph_conditional=0 \
  --json "$out/profile_mobile_pick_place_variants.json" > "$logs/profile.log" 2>&1 \
  || { echo "profile failed:"; tail -n 20 "$logs/profile.log"; } >> "$log"
for v in $variants; do
  [ -n "${opts[$v]+x}" ] || { echo "unknown variant $v (known: ${!opts[*]})" >> "$log"; continue; }
  # shellcheck disable=SC2086  # the options are words
  timeout -k 5 "${RUN_LIMIT:-150}" python -m mppi_gym.cli run mppi_gym/MobilePickPlace-v0 \
    --engine warp --samples 1024 --episodes 10 --seed 1000 ${opts[$v]} \
    --json "$out/mobile_pick_place_warp_k1024_$v.json" > "$logs/run_$v.log" 2>&1
  echo "== $v (exit $?): ${opts[$v]}" >> "$log"
  grep -E "successes|time_to_success|drops|act time" "$logs/run_$v.log" >> "$log"
done
cat "$log"
