#!/usr/bin/env bash
# make bench-align: hhr's time series AR alignment vs OpenCV (SHAH, LI) on simulated walks.
# One JSON line per (method, samples); see bench/align_bench.py for what each field means.
set -euo pipefail
cd "$(dirname "$0")/.."
exec python bench/align_bench.py "$@"
