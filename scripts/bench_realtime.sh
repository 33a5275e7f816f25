#!/usr/bin/env bash
# Realtime benchmark (not a test): deadlines of the 100 Hz loop idle and under two busy loops,
# without and with --realtime-priority.   scripts/bench_realtime.sh [--duration 60]
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
exec python "$ROOT/scripts/bench_realtime.py" "$@"
