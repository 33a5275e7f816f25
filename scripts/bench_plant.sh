#!/usr/bin/env bash
# Plant benchmark (prints figures and ratios against baselines measured in the same run).
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
exec python "$ROOT/scripts/bench_plant.py" "$@"
