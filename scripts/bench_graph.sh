#!/usr/bin/env bash
# Graph benchmark (not a test): bare DDS ring vs the closed loop, real-time factor, latency.
#   scripts/bench_graph.sh [--seconds 5] [--duration 20] [--repeat 3]
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
exec python "$ROOT/scripts/bench_graph.py" "$@"
