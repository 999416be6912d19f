#!/usr/bin/env bash
# Device round A: the fused-tree decision and act at K 1024 per task, 4.2 (new tree) and 3.17
# (old tree) alternating, each process alone on the card.
set -u
S=/tmp/dsite; R=$PWD; W=$OUT/w; mkdir -p $W; T0=$SECONDS
export XLA_PYTHON_CLIENT_PREALLOCATE=false
new() { (cd $R && PYTHONPATH=$S/s42:$S/common:$R timeout $1 python "${@:2}"); }
old() { (cd $S/old && PYTHONPATH=$S/s317:$S/common:$S/old timeout $1 python "${@:2}"); }
left() { echo $(( ${LIMIT:-560} - (SECONDS - T0) )); }
finish() { tar -czf $OUT/roundA.tgz -C $W . ; tail -c 3000 $W/act.log; cat $W/*.jsonl 2>/dev/null | cut -c1-300; exit 0; }
trap finish TERM
nvidia-smi --query-gpu=name,driver_version --format=csv > $W/gpu.txt
old 170 -m mppi_gym.cli bench --engines warp --no-push --ks 1024 --repeats 100 --agent mppi_gym/PandaPush-v0 --variant levels:warp.fused_tree=0 --json $W/tree_317.json > $W/tree_317.log 2>&1
echo "tree_317 done at $((SECONDS-T0)) s" >> $W/act.log
new 170 -m mppi_gym.cli bench --engines warp --no-push --ks 1024 --repeats 100 --agent mppi_gym/PandaPush-v0 --json $W/tree_42.json > $W/tree_42.log 2>&1
echo "tree_42 done at $((SECONDS-T0)) s" >> $W/act.log
for id in ${TASKS:-PandaPush MobilePickPlace PointNav PandaReach PandaPushObjects OmniPushBox OmniPushSphere DiffDrivePushBox}; do
  [ $(left) -gt 100 ] || break
  new 90 $R/benchmarks/mujoco42/scripts/act_times_engine.py $W/act_42.jsonl 1024 3 mppi_gym/$id-v0 >> $W/act.log 2>&1
  [ $(left) -gt 60 ] || break
  old 90 $R/benchmarks/mujoco42/scripts/act_times_engine.py $W/act_317.jsonl 1024 3 mppi_gym/$id-v0 >> $W/act.log 2>&1
  echo "$id done at $((SECONDS-T0)) s" >> $W/act.log
done
grep -h "agent " $W/tree_*.log >> $W/act.log
finish
