#!/usr/bin/env bash
# Main job: set up if needed, then run the default experiment end to end: the full
# wheel-frame-rider plant (Table 1 subject A, flat ground, 5 deg initial tilt) balanced by the
# paper's law on ground truth, in lockstep for 20 s of simulated time.
#   scripts/run_default.sh [-p name:=value ...]     extra -p go to the plant (e.g. -p terrain:=bump)
# Output: runs/<time>-default/ with state.csv and one log per process.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"

RUN="$ROOT/runs/$(date +%Y%m%d-%H%M%S)-default"
mkdir -p "$RUN"
DURATION=${DICYCLE_DURATION:-20.0}
pids=()
cleanup() {
  local pid
  for pid in "${pids[@]}"; do kill -INT "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$pid" 2>/dev/null || true
  done
}
trap 'cleanup; echo "stopped; logs in $RUN"; exit 130' INT TERM

echo "run folder: $RUN (ROS_DOMAIN_ID=$ROS_DOMAIN_ID)"
"$ROOT/install/dicycle_controller/lib/dicycle_controller/scripted_torque" \
  --ros-args -p record_csv:="$RUN/state.csv" > "$RUN/scripted_torque.log" 2>&1 &
pids+=($!)
start=$(date +%s%N)
set +e
"$ROOT/install/dicycle_plant/lib/dicycle_plant/plant" --ros-args -p duration:="$DURATION" "$@" \
  > "$RUN/plant.log" 2>&1
rc=$?
set -e
wall_ns=$(( $(date +%s%N) - start ))
cleanup
if [ "$rc" -ne 0 ]; then
  echo "plant exited with $rc; see $RUN/plant.log:"; tail -5 "$RUN/plant.log"; exit "$rc"
fi
python -c "import sys; d, w = float(sys.argv[1]), int(sys.argv[2]) / 1e9; print(f'simulated {d:g} s in {w:.2f} s wall (real-time factor {d / w:.2f}, including start-up)')" "$DURATION" "$wall_ns"
python -m dicycle_plant.summary "$RUN/state.csv"
echo "output: $RUN/state.csv, logs: $RUN/plant.log $RUN/scripted_torque.log"
