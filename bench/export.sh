#!/usr/bin/env bash
# make bench-export: hhr log export throughput / memory and hhr-foxglove live latency
# (bench/export_bench.py --help). EXPORT_SECONDS (default "60 600": a 1-minute log and the issue's
# 10-minute one, 2.76 M messages, to show memory does not grow with the log); REPEATS=3;
# LIVE_SECONDS=10; ONLY=export|live; RT=1 runs the live part as SCHED_FIFO; LEGACY=1 writes the log
# in the deprecated seq-less types, which a BASELINE_REV from before issue 18 (7ffcc4e) can decode.
# BASELINE_REV="<rev> [<rev>...]": each revision is checked out into a temporary git worktree (its
# hhr_mcap crate, if it has one, built there with cargo) and its export is timed alternately with
# today's on the logs up to 60 s (BASELINE_MAX_SECONDS); the export line gains baseline_* and
# speedup_* (the first revision) and "baselines" (all). Progress goes to stderr; stdout has only
# the JSON lines.
set -euo pipefail
cd "$(dirname "$0")/.."
args=(--seconds ${EXPORT_SECONDS:-60 600})
[ -n "${REPEATS:-}" ] && args+=(--repeats "$REPEATS")
[ -n "${LIVE_SECONDS:-}" ] && args+=(--live-seconds "$LIVE_SECONDS")
[ -n "${ONLY:-}" ] && args+=(--only "$ONLY")
[ -n "${LEGACY:-}" ] && args+=(--legacy-types)   # LEGACY=1: the log in the seq-less types (baselines before issue 18)
[ -n "${RT:-}" ] && args+=(--rt)   # RT=1: the live part as SCHED_FIFO (root)
[ -n "${BASELINE_MAX_SECONDS:-}" ] && args+=(--baseline-max-seconds "$BASELINE_MAX_SECONDS")
if [ -n "${BASELINE_REV:-}" ]; then
  . bench/lib/baseline.sh
  tmps=()
  for rev in $BASELINE_REV; do
    baseline_worktree export "$rev"
    tmps+=("$baseline_tmp")
    args+=(--baseline "$baseline_tree" --baseline-rev "$baseline_rev")
  done
  # baseline_worktree's trap removes only its last checkout: remove them all
  trap 'for t in "${tmps[@]}"; do git worktree remove --force "$t/tree" >/dev/null 2>&1 || true; rm -rf "$t"; done' EXIT
fi
python bench/export_bench.py "${args[@]}" "$@"
