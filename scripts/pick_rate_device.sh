#!/usr/bin/env bash
# MobilePickPlace at K 1024 on a GPU (issue 12): how fast one MPPI iteration can be made without
# losing the task. One process at a time (act times are the point), on the seeds of the
# committed 10/10 run (SEED, default 1000, 10 episodes), each variant a full 10-episode run:
#   base          the task's settings (the committed run: 34 ms act, 10/10)
#   buf           contact pool 96 and 400 constraint rows per world instead of the bound from
#                 every geom pair (432 / 1315): the CPU planner's rollouts peaked at 43 contacts
#                 and 133 rows in a world (benchmarks/NOTES.md); same physics, smaller arrays
#   buf_it5       buf, the solver fixed at 5 iterations without the conditional graph loop
#                 (PandaPush's setting); buf_it6 the same at 6
#   buf_sub1      buf, one planner physics step per control step (half the steps of a rollout)
#   buf_it5_sub1  both
#   buf_t10       buf, horizon 10 instead of 12
# Before the runs, `mppi-gym profile` splits the act of the base and the buffer/solver variants.
# Usage: scripts/pick_rate_device.sh OUT_DIR [VARIANT ...] (default: base buf buf_it5 buf_sub1)
# PROFILE=0 skips the profile. Writes OUT_DIR/profile_mobile_pick_place_variants.json,
# OUT_DIR/mobile_pick_place_warp_k1024_<variant>[_s<SEED>].json and OUT_DIR/pick_rate.log (each
# run's summary lines); the runs' own logs go to LOGS (default /tmp/pick_rate_logs), since a
# device call returns only a few files. RUN_LIMIT seconds per run (default 150). Packages: as
# scripts/mobile_device.sh (the Brax site and the warp site).
set -u
out=${1:?usage: scripts/pick_rate_device.sh OUT_DIR [VARIANT ...]}; shift
variants=${*:-base buf buf_it5 buf_sub1}
seed=${SEED:-1000}
suffix=""; [ "$seed" = 1000 ] || suffix="_s$seed"
buf="--engine-option nconmax=96 --engine-option njmax=400"
it="--engine-option graph_conditional=0 --engine-option iterations"
declare -A opts=([base]="" [buf]="$buf" [buf_it5]="$buf $it=5" [buf_it6]="$buf $it=6"
                [buf_sub1]="$buf --planner-option substeps=1"
                [buf_it5_sub1]="$buf $it=5 --planner-option substeps=1"
                [buf_t10]="$buf --horizon 10")
logs=${LOGS:-/tmp/pick_rate_logs}
mkdir -p "$out" "$logs"
log="$out/pick_rate.log"
if [ "${PROFILE:-1}" != 0 ]; then
  b="nconmax=96,njmax=400"
  timeout -k 5 "${PROFILE_LIMIT:-150}" python -m mppi_gym.cli profile --env mppi_gym/MobilePickPlace-v0 \
    --k 1024 --agent --no-sections --variant "buf:$b" \
    --variant "buf_it4:$b,iterations=4,graph_conditional=0" \
    --variant "buf_it5:$b,iterations=5,graph_conditional=0" \
    --variant "buf_it6:$b,iterations=6,graph_conditional=0" \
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
