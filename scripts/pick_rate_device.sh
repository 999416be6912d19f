#!/usr/bin/env bash
# MobilePickPlace at K 1024 on a GPU (issue 12): how fast one MPPI iteration can be made without
# losing the task. One process at a time (act times are the point), each variant a full
# 10-episode run from SEED (default 1000, the seeds of paper experiment 3's warp row):
#   base   the task's warp copy (a fixed 5 solver iterations, buffers 96 / 400; 2026-12-21 on an
#          H100: 30/30 on seeds 1000, 2000, 3000 at 26-28 ms, benchmarks/NOTES.md)
#   cond   the copy before: the conditional solver loop to the model's cap of 10
#   it4    a fixed 4 iterations; it6 a fixed 6
#   sub1   one planner physics step per control step (half the steps of a rollout)
#   t10    horizon 10 instead of 12
#   pyr    pyramidal friction cones in the planner copy (a cheaper solver step)
# Before the runs, `mppi-gym profile` splits the act of the base and the solver variants.
# Usage: scripts/pick_rate_device.sh OUT_DIR [VARIANT ...] (default: base pyr sub1)
# PROFILE=0 skips the profile. Writes OUT_DIR/profile_mobile_pick_place_variants.json,
# OUT_DIR/mobile_pick_place_warp_k1024_<variant>[_s<SEED>].json and OUT_DIR/pick_rate.log (each
# run's summary lines); the runs' own logs go to LOGS (default /tmp/pick_rate_logs), since a
# device call returns only a few files. RUN_LIMIT seconds per run (default 150). Packages: as
# scripts/mobile_device.sh (the Brax site and the warp site).
set -u
out=${1:?usage: scripts/pick_rate_device.sh OUT_DIR [VARIANT ...]}; shift
variants=${*:-base pyr sub1}
seed=${SEED:-1000}
suffix=""; [ "$seed" = 1000 ] || suffix="_s$seed"
it="--engine-option iterations"
declare -A opts=([base]="" [cond]="$it=10 --engine-option graph_conditional=1"
                [it4]="$it=4" [it6]="$it=6" [sub1]="--planner-option substeps=1"
                [t10]="--horizon 10" [pyr]="--planner-option options.cone=0")
logs=${LOGS:-/tmp/pick_rate_logs}
mkdir -p "$out" "$logs"
log="$out/pick_rate.log"
if [ "${PROFILE:-1}" != 0 ]; then
  timeout -k 5 "${PROFILE_LIMIT:-150}" python -m mppi_gym.cli profile --env mppi_gym/MobilePickPlace-v0 \
    --k 1024 --agent --no-sections --variant "cond:iterations=10,graph_conditional=1" \
    --variant it4:iterations=4 --variant it6:iterations=6 \
    --json "$out/profile_mobile_pick_place_variants.json" > "$logs/profile.log" 2>&1 \
    || { echo "profile failed:"; tail -n 20 "$logs/profile.log"; } >> "$log"
  grep -E "rollout|act|variant" "$logs/profile.log" | tail -n 30 >> "$log"
fi
for v in $variants; do
  [ -n "${opts[$v]+x}" ] || { echo "unknown variant $v (known: ${!opts[*]})" >> "$log"; continue; }
  # shellcheck disable=SC2086  # the options are words
  timeout -k 5 "${RUN_LIMIT:-150}" python -m mppi_gym.cli run mppi_gym/MobilePickPlace-v0 \
    --engine warp --samples 1024 --episodes 10 --seed "$seed" ${opts[$v]} \
    --json "$out/mobile_pick_place_warp_k1024_$v$suffix.json" > "$logs/run_$v.log" 2>&1
  echo "== $v seed $seed (exit $?): ${opts[$v]}" >> "$log"
  grep -E "successes|time_to_success|drops|act time|rror" "$logs/run_$v.log" | tail -n 8 >> "$log"
done
cat "$log"
