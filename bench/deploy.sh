#!/usr/bin/env bash
# make bench-deploy: drawing-lab on the real procman across two network namespaces
# (root): hop latency loopback vs veth, start time, 1 kHz rates and loss over
# 60 s, recovery from a 2 s partition. See bench/deploy_bench.py (--help).
set -euo pipefail
cd "$(dirname "$0")/.."
exec python bench/deploy_bench.py "$@"
