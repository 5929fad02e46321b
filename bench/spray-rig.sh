#!/usr/bin/env bash
# make bench-spray-rig: the whole spray-sim rig (procman/spray-sim.procman, every
# process real, on a private LCM port) at --speed 1 in the auto and semi modes,
# once as it is and once beside two extra CPU-bound processes, then the
# drawing-sim rig (the one with hhr-ik) the same two ways. One JSON line per run
# (bench/spray_rig_bench.py says what each figure is).
#   6 runs x (60 s + ~15 s start/stop) ~ 8 min;  QUICK=1: 6 x 15 s ~ 3 min.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PWD/build/bin:$PATH"
exec python bench/spray_rig_bench.py "$@"
