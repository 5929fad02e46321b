#!/usr/bin/env bash
# make bench-drawing: simulated expert and novice draw the four phrases in both tactical modes.
# One JSON line per case (see bench/drawing_bench.py); extra args pass through (--help).
set -euo pipefail
cd "$(dirname "$0")/.."
exec python bench/drawing_bench.py "$@"
