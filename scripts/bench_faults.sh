#!/usr/bin/env bash
# Fault benchmark (not a test): every fault case on the node graph, one table (verdict, time to
# verdict, messages lost in the bag before the fault, orphans).
#   scripts/bench_faults.sh [--cases fall,kill_controller] [--out DIR]
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
exec python "$ROOT/scripts/bench_faults.py" "$@"
