#!/usr/bin/env bash
# Regenerate logs/reference/sim-world-6s.lcmlog: 6 s of the simulated world
# (default config: wander path, 1 kHz IMU, 100 Hz mocap 13 ms late, mocap
# dropouts at 0.5 per second) with ground truth at 100 Hz, recorded by hhr-logger. Tests
# replay it into hhr-eskf (tests/integration/test_eskf_reference_log.py).
set -euo pipefail
cd "$(dirname "$0")/.."
out=logs/reference/sim-world-6s.lcmlog
export LCM_DEFAULT_URL="udpm://239.255.76.67:7799?ttl=0&recv_buf_size=4194304"
build/bin/hhr-logger --force "$out" & logger=$!
sleep 0.5
.venv/bin/hhr-sim --config config/sim/world.toml --duration 6 --speed 1 --quiet \
  --set mocap.dropout_rate_hz=0.5 --set mocap.dropout_mean_s=0.2 --set seed=7
sleep 0.3
kill -INT $logger; wait $logger
.venv/bin/hhr log info "$out"
