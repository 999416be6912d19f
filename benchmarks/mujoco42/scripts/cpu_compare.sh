#!/usr/bin/env bash
# CPU, this machine: act median per task at its default K on the mujoco engine, 4.2 (this tree,
# /work/venv42) and 3.17 (cd2dc89 in /work/wt-old, /work/main/.venv) alternating run by run.
set -u
OUT=${1:-/tmp/cpu_compare}; mkdir -p $OUT; R=/work/main
export ENGINE=mujoco
for round in 1 2; do
  for id in PointNav PandaReach PandaPush PandaPushObjects OmniPushBox OmniPushSphere DiffDrivePushBox MobilePickPlace; do
    (cd /tmp && PYTHONPATH=$R /work/venv42/bin/python $R/benchmarks/mujoco42/scripts/act_times_engine.py $OUT/act_42.jsonl 0 6 mppi_gym/$id-v0 >> $OUT/log 2>&1)
    (cd /tmp && PYTHONPATH=/work/wt-old /work/main/.venv/bin/python $R/benchmarks/mujoco42/scripts/act_times_engine.py $OUT/act_317.jsonl 0 6 mppi_gym/$id-v0 >> $OUT/log 2>&1)
  done
done
