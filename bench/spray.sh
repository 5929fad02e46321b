#!/usr/bin/env bash
# make bench-spray: the thesis's planner-vs-greedy comparison (ch. 6.3.1), one JSON
# line per method. QUICK=1 runs a subset (under a minute); RAYCAST=1 instead
# compares the ray casters (Embree vs CGAL's AABB tree). One core: BLAS threads off.
# BASELINE_REV=<rev>: that revision is checked out into a temporary git worktree (and
# its C++ planner extension built there, if it has one) and its planner is timed
# alternately with today's in the same run; the planner line gains baseline_* and speedup.
# Progress goes to stderr; stdout has only the JSON lines.
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
quick=()
[ "${QUICK:-0}" != 0 ] && quick=(--quick)
if [ "${RAYCAST:-0}" = 1 ]; then
  exec python bench/spray_bench.py --raycast "${quick[@]}"   # QUICK=1: 200 000 rays instead of 1 000 000
fi
# SPRAY_SET="planner.edge_score=need nozzle.flow=2.5e-3": the same comparison with other settings
sets=()
for kv in ${SPRAY_SET:-}; do sets+=(--set "$kv"); done
baseline=()
if [ -n "${BASELINE_REV:-}" ]; then
  . bench/lib/baseline.sh
  baseline_worktree spray "$BASELINE_REV"
  rev=$baseline_rev tmp=${baseline_tree%/tree}
  if [ -d "$tmp/tree/c_modules/spray" ]; then
    # that revision's planner has C++: build its extension there (the rest is not needed)
    echo "bench-spray: building $rev's planner extension in $tmp/tree/build" >&2
    lcm_dir=$(python -c 'import lcm, pathlib; print(pathlib.Path(lcm.__file__).parents[1] / "lib/lcm/cmake")')
    cmake -S "$tmp/tree" -B "$tmp/tree/build" -G Ninja -DCMAKE_BUILD_TYPE=Release -Dlcm_DIR="$lcm_dir" \
      -DPython_EXECUTABLE="$(command -v python)" >/dev/null
    cmake --build "$tmp/tree/build" --target hhr_spray_ext >&2
  fi
  baseline=(--baseline "$tmp/tree" --baseline-rev "$rev")
fi
python bench/spray_bench.py "${quick[@]}" "${sets[@]}" "${baseline[@]}"
