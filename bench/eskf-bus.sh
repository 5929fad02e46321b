#!/usr/bin/env bash
# make bench-eskf-bus: hhr-eskf's latency (IMU received -> STATE_ROBOT published)
# over the real LCM bus on loopback, with a real-time 1 kHz IMU stream.
set -euo pipefail
cd "$(dirname "$0")/.."
port=$(( 27000 + $$ % 1000 ))
# 4 MB receive buffers: a descheduled reader on a shared machine must not lose datagrams.
export LCM_DEFAULT_URL="udpm://239.255.76.67:${port}?ttl=0&recv_buf_size=4194304"
# --rt-priority: SCHED_FIFO where permitted (root or CAP_SYS_NICE), else it runs normally.
duration=${ESKF_BUS_DURATION:-10}
state=$(mktemp)
quick=()
[ "$duration" -gt 3 ] 2>/dev/null && quick=(--quick "make bench-eskf-bus ESKF_BUS_DURATION=3")
# the work: hhr-eskf's start, then duration s of a real-time IMU stream (paced by the clock)
python -m hhr.benchtime start "$state" eskf-bus "hhr-eskf's start, then $duration s of 1 kHz IMU in real time" \
  "${quick[@]}" start=1 stream=$((duration + 1))
hhr-eskf --config config/eskf.toml --rt-priority "${ESKF_RT_PRIORITY:-50}" &
pid=$!
trap 'kill $pid 2>/dev/null; wait $pid 2>/dev/null || true; rm -f "$state"' EXIT
sleep 0.5
python -m hhr.benchtime done "$state"
hhr-eskf-bus-bench --duration "$duration" "$@"
python -m hhr.benchtime done "$state"
