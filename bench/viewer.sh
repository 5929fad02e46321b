#!/usr/bin/env bash
# make bench-viewer: latency from an LCM publish to the page having drawn it, and the
# page's frame rate under the spray rig's load (10 Hz paint of a ~20k-face mesh +
# 100 Hz poses), in headless Debian chromium. Prints one JSON line.
set -euo pipefail
cd "$(dirname "$0")/.."
exec python bench/viewer_bench.py "$@"
