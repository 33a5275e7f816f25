#!/usr/bin/env bash
# The dicycle command's benchmark: topic hz against the plant's rate, start-up against bare rclpy.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
source scripts/env.sh
exec python scripts/bench_cli.py "$@"
