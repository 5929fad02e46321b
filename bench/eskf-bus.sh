#!/usr/bin/env bash
# make bench-eskf-bus: hhr-eskf's latency (IMU received -> STATE_ROBOT published)
# over the real LCM bus on loopback, with a real-time 1 kHz IMU stream.
set -euo pipefail
cd "$(dirname "$0")/.."
port=$(( 27000 + $$ % 1000 ))
# 4 MB receive buffers: a descheduled reader on a shared machine must not lose datagrams.
export LCM_DEFAULT_URL="udpm://239.255.76.67:${port}?ttl=0&recv_buf_size=4194304"
# --rt-priority: SCHED_FIFO where permitted (root or CAP_SYS_NICE), else it runs normally.
hhr-eskf --config config/eskf.toml --rt-priority "${ESKF_RT_PRIORITY:-50}" &
pid=$!
trap 'kill $pid 2>/dev/null; wait $pid 2>/dev/null || true' EXIT
sleep 0.5
hhr-eskf-bus-bench --duration "${ESKF_BUS_DURATION:-10}" "$@"
