# What every device round script shares (sourced, with $OUT set): the environment of a run on
# the unpacked site, steps under a time budget for the whole call, and the packing of $OUT.
# LIMIT: seconds the call may use (default 570 of the device's 600).
export PYTHONPATH=/tmp/site312:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false
T0=$SECONDS; LIMIT=${LIMIT:-570}
left() { echo $(( LIMIT - (SECONDS - T0) )); }
run() {  # run SECONDS NAME CMD...: a step under its own timeout, its log in $OUT/logs
  local budget=$1 name=$2; shift 2
  local have; have=$(left)
  (( have < 30 )) && { echo "skipped $name: $have s left" | tee -a "$OUT/round.log"; return; }
  (( budget > have - 10 )) && budget=$(( have - 10 ))
  echo "start $name at $((SECONDS - T0)) s (budget $budget s)" >> "$OUT/round.log"
  timeout "$budget" "$@" > "$OUT/logs/$name.log" 2>&1
  echo "end $name at $((SECONDS - T0)) s, exit $?" >> "$OUT/round.log"
}
pack() {  # the round's log, each step's last lines, and everything under $OUT in one file
  cat "$OUT/round.log"; tail -n 4 "$OUT"/logs/*.log
  tar -czf /tmp/round.tgz -C "$OUT" . && mv /tmp/round.tgz "$OUT/round.tgz"
}
mkdir -p "$OUT/logs"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > "$OUT/gpu.txt"
