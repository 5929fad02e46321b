#!/usr/bin/env bash
# make bench-lcmlog: hhr.lcmlog (the project's one log reader) vs liblcm's lcm.EventLog, plain iteration.
set -euo pipefail
cd "$(dirname "$0")/.."
exec python bench/lcmlog_bench.py "$@"
