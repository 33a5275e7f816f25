#!/usr/bin/env bash
# Sweep benchmark (issue 14): batch engine vs node graph, batch protocol, Dask scaling, memory.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
exec python "$ROOT/scripts/bench_sweep.py" "$@"
