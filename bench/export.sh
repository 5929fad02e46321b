#!/usr/bin/env bash
# make bench-export: hhr log export throughput / memory and hhr-foxglove live latency
# (bench/export_bench.py --help). EXPORT_SECONDS="600" exports the 10-minute log
# (default "20 60": two sizes, to show memory does not grow with the log); LIVE_SECONDS=10;
# RT=1 runs the live part as SCHED_FIFO, what the code does when the machine lets it run.
set -euo pipefail
args=()
[ -n "${EXPORT_SECONDS:-}" ] && args+=(--seconds $EXPORT_SECONDS)
[ -n "${LIVE_SECONDS:-}" ] && args+=(--live-seconds "$LIVE_SECONDS")
[ -n "${RT:-}" ] && args+=(--rt)   # RT=1: the live part as SCHED_FIFO (root)
exec python bench/export_bench.py "${args[@]}" "$@"
