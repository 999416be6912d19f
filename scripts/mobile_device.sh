#!/usr/bin/env bash
# The issue-12 mobile runs on a GPU: every task and start pose, MuJoCo Warp, K = 1024,
# 20 seeds from 1000 (seeds no tuning run has used); the box and the diff drive from 2000,
# since their failed episodes of 1000-1019 were traced to change their costs. Runs go in parallel (one process each):
# success and time to success are in simulated seconds and do not depend on it, act times do.
# Usage: scripts/mobile_device.sh OUT_DIR [RUN ...]
#   RUN: box_A box_B sphere_A sphere_B diff_A diff_B (the default: all six) or pick
#   (MobilePickPlace, no start pose; run it alone when its act time matters).
# EPISODES (default 20) per push run, PICK_EPISODES (default 10) for pick; WARMUP=0 skips
# the kernel build run; RUN_LIMIT seconds per run (default none): a run past it is
# stopped (SIGTERM; background jobs ignore SIGINT), its finished episodes kept in the JSON
# (which is rewritten after every episode and then says "complete": false).
# Packages (the device has no registry): the Brax round's site (scripts/brax_device.sh: mujoco,
# gymnasium, ...) and a warp site (warp-lang, mujoco-warp, ~84 MB: three parts, one per call,
# each copied to /tmp/stage), both unpacked into /tmp/site312 and put on PYTHONPATH; the warp
# site alone fails at `import gymnasium`.
set -u
out=${1:?usage: scripts/mobile_device.sh OUT_DIR [RUN ...]}; shift
runs=${*:-box_A box_B sphere_A sphere_B diff_A diff_B}
declare -A ids=([box]=OmniPushBox-v0 [sphere]=OmniPushSphere-v0 [diff]=DiffDrivePushBox-v0
               [pick]=MobilePickPlace-v0)
declare -A seeds=([box]=2000 [sphere]=1000 [diff]=2000 [pick]=1000)
declare -A names=([box]=omni_push_box [sphere]=omni_push_sphere [diff]=diff_drive_push_box
                 [pick]=mobile_pick_place)
mkdir -p "$out"
# Every run is its own JAX process on the one GPU (the MPPI update): none may take JAX's default
# 75 % of the GPU's memory up front, or the second process fails to start.
export XLA_PYTHON_CLIENT_PREALLOCATE=${XLA_PYTHON_CLIENT_PREALLOCATE:-false}
# One short box episode first builds MuJoCo Warp's kernels (~2 min, cached for the machine's
# life), so that the parallel runs do not all build the same ones at once.
if [ "${WARMUP:-1}" != 0 ]; then
  python -m mppi_gym.cli run mppi_gym/OmniPushBox-v0 --engine warp --samples 1024 --episodes 1 \
    --env-kwarg max_episode_steps=2 > "$out/warmup.log" 2>&1 || tail -n 20 "$out/warmup.log"
fi
for run in $runs; do
  task=${run%_*}; start=${run#*_}
  if [ "$task" = pick ]; then opts=(); name=${names[$task]}; episodes=${PICK_EPISODES:-10}
  else opts=(--env-kwarg "start='$start'"); name=${names[$task]}_$start
       episodes=${EPISODES:-20}; fi
  timeout -k 5 "${RUN_LIMIT:-0}" python -m mppi_gym.cli run "mppi_gym/${ids[$task]}" --engine warp --samples 1024 \
    --episodes "$episodes" --seed "${seeds[$task]}" "${opts[@]}" \
    --json "$out/${name}_warp_k1024.json" > "$out/$run.log" 2>&1 &
done
wait
tail -n 3 "$out"/*.log
