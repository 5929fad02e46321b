#!/usr/bin/env bash
# make bench-spray: the thesis's planner-vs-greedy comparison (ch. 6.3.1), one JSON
# line per method. QUICK=1 runs a subset (under a minute); RAYCAST=1 instead
# compares the ray casters (Embree vs CGAL's AABB tree). One core: BLAS threads off.
# Progress goes to stderr; stdout has only the JSON lines.
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
if [ "${RAYCAST:-0}" = 1 ]; then
  exec python bench/spray_bench.py --raycast
fi
# SPRAY_SET="planner.edge_score=need nozzle.flow=2.5e-3": the same comparison with other settings
sets=()
for kv in ${SPRAY_SET:-}; do sets+=(--set "$kv"); done
quick=()
[ "${QUICK:-0}" != 0 ] && quick=(--quick)
exec python bench/spray_bench.py "${quick[@]}" "${sets[@]}"
