#!/usr/bin/env bash
# Graph benchmark (not a test): bare DDS ring vs the closed loop, real-time factor, latency, start-up,
# the protocol warm and fresh, realtime deadlines (about 20 min; see scripts/bench_graph.py --help).
#   scripts/bench_graph.sh [--seconds 5] [--duration 20] [--repeat 3]
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
exec python "$ROOT/scripts/bench_graph.py" "$@"
