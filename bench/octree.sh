#!/usr/bin/env bash
# make bench-octree: hhr octree vs scipy cKDTree vs brute force, plus the phrase heatmaps.
# One JSON line per case (see bench/octree_bench.py); extra args pass through (--help).
set -euo pipefail
cd "$(dirname "$0")/.."
exec python bench/octree_bench.py "$@"
