#!/usr/bin/env bash
# make bench-eskf: the ESKF's delay methods x scenarios on a synthetic 60 s
# hand-held recording (C++ harness, no LCM). One JSON line per result.
set -euo pipefail
exec hhr-eskf-bench --duration "${ESKF_BENCH_DURATION:-60}" --repeats "${ESKF_BENCH_REPEATS:-5}" "$@"
