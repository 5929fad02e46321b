#!/usr/bin/env bash
# The estimator's change indication (as PX4's ekf2 change_indication/ CSVs):
# hhr-eskf replays logs/reference/sim-world-6s.lcmlog with no bus and writes
# every 50th state and its final counters. `make eskf-trace` rewrites the
# committed trace, so a change of the filter's behaviour shows as a diff in the
# commit that makes it; tests/integration/test_eskf_reference_log.py fails
# until the trace is regenerated.
#   tools/eskf-trace.sh [OUT.csv]   (default: the committed trace)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-tests/c_modules/eskf/change_indication/sim-world-6s.csv}
# The reference log's marker on the robot (tools/record-reference-log.sh, config/sim/world.toml).
exec build/bin/hhr-eskf --config config/eskf.toml \
  --set 'mocap.marker_pos_m=[0.03,0.02,0.06]' --set 'mocap.marker_quat=[0.988771,0.0,0.0,0.149438]' \
  --replay logs/reference/sim-world-6s.lcmlog --trace "$out"
