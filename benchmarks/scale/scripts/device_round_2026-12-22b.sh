#!/usr/bin/env bash
# The second device round of 2026-12-22 (issues 32-34), one phase per device call, each process
# alone on the card, everything packed into $OUT/round.tgz at the end (a call returns at most
# eight files):
#   A: episodes per minute with E = 1, 4, 8 episodes per MuJoCo Warp graph at K 1024, with the
#      worlds made and both jitted paths compiled before the clock (PandaPush 64 episodes,
#      MobilePickPlace 32);
#   B: MobilePickPlace at K 1024 towards 50 Hz: the task's planner copy and cheaper ones, ten
#      episodes on seeds 11000-11009; a copy at <= 20 ms act median with 10/10 goes on to seeds
#      12000-12009 and 13000-13009 (three sets no run had used);
#   C: every planner on MobilePickPlace at K 1024 (ten episodes in one engine call), then
#      risk-aware MPPI at MPPI's number of sequences (K x V = 8192, one episode per call).
# Usage (on the device, site unpacked): PHASE=A bash benchmarks/scale/scripts/device_round_2026-12-22b.sh
set -u
. "$(dirname "$0")/round_steps.sh"
fits() {  # fits JSON: 10/10 and act median <= 20 ms
  python -c "import json,sys; s=json.load(open(sys.argv[1]))['summary']; \
sys.exit(0 if s['successes'] == s['episodes'] == 10 and s['act_ms']['median'] <= 20.0 else 1)" "$1"
}
mkdir -p "$OUT/scale" "$OUT/rate" "$OUT/planners"
PICK=mppi_gym/MobilePickPlace-v0
case "${PHASE:-A}" in
A)
  run 200 batch_PandaPush python scripts/batch_episodes.py --env mppi_gym/PandaPush-v0 \
    --engine warp --samples 1024 --sizes 1,4,8 --episodes 64 --seed 9200 \
    --out "$OUT/scale/batch_episodes_PandaPush_warp_k1024.json"
  run 360 batch_MobilePickPlace python scripts/batch_episodes.py --env "$PICK" \
    --engine warp --samples 1024 --sizes 1,4,8 --episodes 32 --seed 9200 \
    --out "$OUT/scale/batch_episodes_MobilePickPlace_warp_k1024.json"
  ;;
B)
  declare -A COPY=(
    [task]=""
    [h10]="--horizon 10"
    [pyramidal]="--planner-option options.cone=0"
    [h10_pyramidal]="--horizon 10 --planner-option options.cone=0"
    [it4]="--engine-option iterations=4")
  for name in task h10 pyramidal h10_pyramidal it4; do
    for seed in 11000 12000 13000; do
      json="$OUT/rate/mobile_pick_place_warp_k1024_${name}_s$seed.json"
      # shellcheck disable=SC2086  # COPY holds several options
      run 90 "rate_${name}_s$seed" python -m mppi_gym.cli run "$PICK" --engine warp \
        --samples 1024 --episodes 10 --seed "$seed" ${COPY[$name]} --json "$json"
      [ -f "$json" ] && fits "$json" || break
    done
  done
  ;;
C)
  run 420 planners python scripts/planner_sweep.py --tasks MobilePickPlace \
    --planners mppi,ps,annealed,risk,cem --engine warp --samples 1024 --batch-episodes 10 \
    --out "$OUT/planners"
  argv=$(python scripts/planner_sweep.py --tasks MobilePickPlace --planners risk \
    --engine warp --samples 1024 --out "$OUT/planners" --dry-run | grep -- '__risk-kv')
  run 300 planners_risk_kv ${argv/#mppi-gym/python -m mppi_gym.cli}
  ;;
esac
pack
