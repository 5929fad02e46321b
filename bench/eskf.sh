#!/usr/bin/env bash
# make bench-eskf: the ESKF's delay methods x scenarios on a synthetic 60 s
# hand-held recording (C++ harness, no LCM). One JSON line per result.
# ESKF_BENCH_DURATION=10 ESKF_BENCH_REPEATS=1: the quick variant.
set -euo pipefail
cd "$(dirname "$0")/.."
duration=${ESKF_BENCH_DURATION:-60}
repeats=${ESKF_BENCH_REPEATS:-5}
scenarios=(aligned phase jitter clock)
if [ $# -gt 0 ]; then scenarios=(given); fi   # options of hhr-eskf-bench given: one run with them
# the work: per scenario, 4 methods x repeats x duration s of 1 kHz filtering at ~5.5 ms of CPU per
# filtered second (measured here, 21 Dec 2026), slowed by the share of a core a short probe gets
read -r slow why < <(python -c 'from hhr.benchtime import cpu_slowdown; print(*cpu_slowdown())')
per=$(python -c "print(4 * $repeats * $duration * 0.0055 * $slow + 2)")   # + 2 s: the harness starts and records
steps=()
for s in "${scenarios[@]}"; do steps+=("$s=$per"); done
quick=()
[ "$duration" != 10 ] || [ "$repeats" != 1 ] && quick=(--quick "make bench-eskf ESKF_BENCH_DURATION=10 ESKF_BENCH_REPEATS=1")
state=$(mktemp)
trap 'rm -f "$state"' EXIT
python -m hhr.benchtime start "$state" eskf \
  "${#scenarios[@]} scenarios x 4 methods x $repeats repeats of $duration s at 1 kHz, ~5.5 ms of CPU per filtered s, $why" \
  "${quick[@]}" "${steps[@]}"
first=1
for s in "${scenarios[@]}"; do
  if [ "$s" = given ]; then
    hhr-eskf-bench --duration "$duration" --repeats "$repeats" "$@"
  elif [ $first = 1 ]; then
    hhr-eskf-bench --duration "$duration" --repeats "$repeats" --scenario "$s"
  else  # the component timings once, from the first run
    hhr-eskf-bench --duration "$duration" --repeats "$repeats" --scenario "$s" | grep -v '"bench":"eskf_components"'
  fi
  first=0
  python -m hhr.benchtime done "$state"
done
