#!/usr/bin/env bash
# make bench-export: hhr log export throughput / memory and hhr-foxglove live latency
# (bench/export_bench.py --help). EXPORT_SECONDS (default "60 600": a 1-minute log and the issue's
# 10-minute one, 2.76 M messages, to show memory does not grow with the log); REPEATS=3;
# LIVE_SECONDS=10; ONLY=export|live; RT=1 runs the live part as SCHED_FIFO.
# BASELINE_REV=<rev>: that revision is checked out into a temporary git worktree and its export is
# timed alternately with today's on the logs up to 60 s (BASELINE_MAX_SECONDS); the export line
# gains baseline_* and speedup_*. Progress goes to stderr; stdout has only the JSON lines.
set -euo pipefail
cd "$(dirname "$0")/.."
args=(--seconds ${EXPORT_SECONDS:-60 600})
[ -n "${REPEATS:-}" ] && args+=(--repeats "$REPEATS")
[ -n "${LIVE_SECONDS:-}" ] && args+=(--live-seconds "$LIVE_SECONDS")
[ -n "${ONLY:-}" ] && args+=(--only "$ONLY")
[ -n "${RT:-}" ] && args+=(--rt)   # RT=1: the live part as SCHED_FIFO (root)
[ -n "${BASELINE_MAX_SECONDS:-}" ] && args+=(--baseline-max-seconds "$BASELINE_MAX_SECONDS")
if [ -n "${BASELINE_REV:-}" ]; then
  . bench/lib/baseline.sh
  baseline_worktree export "$BASELINE_REV"
  args+=(--baseline "$baseline_tree" --baseline-rev "$baseline_rev")
fi
python bench/export_bench.py "${args[@]}" "$@"
