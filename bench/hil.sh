#!/usr/bin/env bash
# make bench-hil: the hardware rigs through the hardware path against simulated devices at the wire,
# beside the oracle run of the same seeded world (see bench/hil_bench.py; --help).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PWD/build/bin:$PATH"   # the venv and our programs, called directly too
exec python bench/hil_bench.py "$@"
