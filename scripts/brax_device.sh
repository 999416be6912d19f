#!/usr/bin/env bash
# The GPU round of the Brax PPO baseline (issue 14): shaped reward and feature maps, as the SB3
# baselines train, on PointNav and then PandaReach (one after the other on the same GPU),
# each followed by the evaluation of its saved policy on seeds 0..EPISODES-1 in the Gymnasium
# world (scripts/train_brax.py).
#
#     bash scripts/brax_device.sh OUT_DIR
#
# writes OUT_DIR/brax_ppo_point_nav.{json,npz,log}, OUT_DIR/brax_ppo_panda_reach.{json,npz,log}
# and OUT_DIR/brax_device.log (the device, each task's exit status and wall time).
#
# Budget: about 420 s of wall time for both, JIT compilation included. Each task trains until
# its step budget or its wall budget (--max-wall-s, counted from the trainer's start: training
# ends at the Brax evaluation after which another stretch like the last would pass it, and
# keeps the policy evaluated there), then saves and evaluates; a hard `timeout` per task (the
# wall budget plus about 55 s for imports, saving and the evaluation) keeps one slow task from
# eating the other's time. PointNav: wall 120 s, limit 175 s; PandaReach, whose MJX step
# compiles about three times longer (on a CPU: 400 s against 120 s for Brax's evaluation
# program): wall 175 s, limit 235 s.
#
# Sizes are those mujoco_playground gives Brax PPO on its MJX manipulation tasks (2048-4096
# envs, minibatches of 512 x 32, unroll 10, 8 updates per batch, lr 1e-3, gradient clipping 1,
# a 4 x 32 policy and a 5 x 256 value network), with discount 0.99 for PointNav's longer
# episodes (250 steps) and 0.97 for PandaReach's (100), and 20 evaluations (the learning
# curve). Every env keeps the start it drew (no resets between evaluations: the bank of
# 1024 / 512 layouts, not the resets, bounds the variety, and a reset program would be one
# more compilation).
#
# On the device (no package registry there) the packages it lacks fit one part of 13 MB, so one
# call runs the whole round: stage them here with
#     ../shared/device/stage-site.sh mujoco==3.17.0 mujoco-mjx==3.17.0 gymnasium==1.4.0 \
#         farama-notifications cloudpickle trimesh brax==0.14.2 jaxopt ml_collections glfw tensorboardX
# (it writes .device-site/1), then call the device with that folder carried and
#     cat .device-site/1/part-* | xz -d | tar -xf - -C /tmp && \
#         export PYTHONPATH=/tmp/site312:$PWD && bash scripts/brax_device.sh $OUT/brax
#
# Every size can be overridden from the environment, e.g. a CPU check that it runs end to end:
#     TIMESTEPS=2000 NUM_ENVS=8 BATCH_SIZE=8 NUM_MINIBATCHES=2 UNROLL=8 NUM_EVALS=2 \
#     NUM_EVAL_ENVS=4 LAYOUTS=2 EPISODES=2 POLICY_LAYERS=16 VALUE_LAYERS=16 \
#     WALL_S=100000 LIMIT_S=100000 bash scripts/brax_device.sh /tmp/brax_check
# (TIMESTEPS, NUM_ENVS, DISCOUNTING, WALL_S, LIMIT_S and LAYOUTS set both tasks; POINT_NAV_* and
# PANDA_REACH_* set one; TASKS="point_nav" or "panda_reach" runs one task only.)
# REWARD_WEIGHTS="contact=10 ..." sets shaped-reward weights over the tasks' own (both tasks;
# POINT_NAV_REWARD_WEIGHTS / PANDA_REACH_REWARD_WEIGHTS one;
# train_brax.py --reward-weight), as train_sb3.py --reward-weight does; by default PointNav's
# own weights, and PandaReach's with the clearance term of its SAC runs. PANDA_REACH_FEATURES
# (default reach_links) sets PandaReach's feature map.
set -uo pipefail

# run_task NAME ID FEATURES TIMESTEPS NUM_ENVS DISCOUNTING WALL_S LIMIT_S LAYOUTS WEIGHTS
run_task() {
  local name=$1 id=$2 features=$3 timesteps=$4 envs=$5 discount=$6 wall=$7 limit=$8 layouts=$9
  local weights=${10}
  local start=$SECONDS rc
  timeout --kill-after=15 "$limit" "$PY" scripts/train_brax.py "$id" \
    --reward shaped --features "$features" \
    --timesteps "$timesteps" --num-envs "$envs" --batch-size "${BATCH_SIZE:-512}" \
    --num-minibatches "${NUM_MINIBATCHES:-32}" --unroll-length "${UNROLL:-10}" \
    --num-updates-per-batch "${UPDATES:-8}" --learning-rate "${LEARNING_RATE:-1e-3}" \
    --entropy-cost "${ENTROPY_COST:-1e-2}" --discounting "$discount" \
    --max-grad-norm "${MAX_GRAD_NORM:-1.0}" \
    --policy-layers "${POLICY_LAYERS:-32,32,32,32}" \
    --value-layers "${VALUE_LAYERS:-256,256,256,256,256}" \
    --num-evals "${NUM_EVALS:-20}" --num-eval-envs "${NUM_EVAL_ENVS:-128}" \
    --num-resets-per-eval "${NUM_RESETS_PER_EVAL:-0}" --layouts "$layouts" \
    --episodes "${EPISODES:-100}" --max-wall-s "$wall" --seed "${SEED:-0}" \
    ${weights:+$(printf -- '--reward-weight %s ' $weights)} \
    --model "$OUT/brax_ppo_$name.npz" --json "$OUT/brax_ppo_$name.json" \
    > "$OUT/brax_ppo_$name.log" 2>&1
  rc=$?
  if [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then
    echo "$name: killed at the ${limit} s limit" | tee -a "$LOG"
  fi
  echo "$name: exit $rc after $((SECONDS - start)) s; $(tail -1 "$OUT/brax_ppo_$name.log")" \
    | tee -a "$LOG"
  [ "$rc" -eq 0 ] || status=1
}

# The whole round is one function, read before it runs: editing this file meanwhile
# cannot change a round in progress.
main() {
  OUT=${1:?usage: bash scripts/brax_device.sh OUT_DIR}
  mkdir -p "$OUT" && OUT=$(cd "$OUT" && pwd) || return 2  # absolute: the round runs from the root
  cd "$(dirname "$0")/.."
  PY=${PYTHON:-python}
  # A rerun on the same machine reuses the compiled programs.
  export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/mppi_gym_jax_cache}

  LOG="$OUT/brax_device.log"
  {
    echo "brax_device.sh $(date -u +%FT%TZ) on $(hostname)"
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null \
      || echo "no nvidia-smi"
    "$PY" -c "import jax; print('jax', jax.__version__, jax.devices())" 2>&1 | tail -1
  } | tee "$LOG"

  status=0
  local tasks=" ${TASKS:-point_nav panda_reach} " task  # TASKS="point_nav": a shorter round
  for task in $tasks; do
    case $task in point_nav|panda_reach) ;;
      *) echo "error: TASKS: unknown task '$task'; the tasks: point_nav panda_reach" >&2
         return 2 ;;
    esac
  done
  # PointNav: 3 DOF, 5 sphere-cylinder pairs (MJX: by the cylinder's SDF), 1 physics step per step.
  [[ $tasks == *" point_nav "* ]] && run_task point_nav mppi_gym/PointNav-v0 point_nav \
    "${POINT_NAV_TIMESTEPS:-${TIMESTEPS:-60000000}}" "${POINT_NAV_NUM_ENVS:-${NUM_ENVS:-4096}}" \
    "${POINT_NAV_DISCOUNTING:-${DISCOUNTING:-0.99}}" \
    "${POINT_NAV_WALL_S:-${WALL_S:-120}}" "${POINT_NAV_LIMIT_S:-${LIMIT_S:-175}}" \
    "${POINT_NAV_LAYOUTS:-${LAYOUTS:-1024}}" "${POINT_NAV_REWARD_WEIGHTS:-${REWARD_WEIGHTS:-}}"
  # PandaReach: 7 DOF, 15 capsules against 5 spheres, 2 physics steps per control step.
  # The input and reward of the SB3 SAC runs past 90 % (benchmarks/NOTES.md): the arm's gaps to
  # the obstacles, and the clearance term within 5 cm.
  [[ $tasks == *" panda_reach "* ]] && run_task panda_reach mppi_gym/PandaReach-v0 \
    "${PANDA_REACH_FEATURES:-reach_links}" \
    "${PANDA_REACH_TIMESTEPS:-${TIMESTEPS:-20000000}}" "${PANDA_REACH_NUM_ENVS:-${NUM_ENVS:-2048}}" \
    "${PANDA_REACH_DISCOUNTING:-${DISCOUNTING:-0.97}}" \
    "${PANDA_REACH_WALL_S:-${WALL_S:-175}}" "${PANDA_REACH_LIMIT_S:-${LIMIT_S:-235}}" \
    "${PANDA_REACH_LAYOUTS:-${LAYOUTS:-512}}" \
    "${PANDA_REACH_REWARD_WEIGHTS:-${REWARD_WEIGHTS:-clearance=1 clearance_margin=0.05}}"

  echo "total $SECONDS s; exit $status" | tee -a "$LOG"
  return "$status"
}

main "$@"
exit $?
