#!/usr/bin/env bash
# make bench-ik: kinematics timings, round trips and workspace over 10^6 random
# reachable targets (hhr-ik-bench kin, one core), then the STATE_ROBOT ->
# JOINT_CMD latency through a real hhr-ik over LCM on loopback.
#   bench/ik.sh [--plot]   --plot also redraws docs/ik_workspace.png
# IK_BENCH_N (default 10^6) and IK_BENCH_BUS_N (5000): fewer targets / round trips.
# One JSON line per result.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$PWD/.venv/bin:$PWD/build/bin:$PATH"
plot=0
[ "${1:-}" = "--plot" ] && plot=1

mkdir -p build/bench
# Pin to one core so the timings are not spread over migrations (if taskset exists).
pin=""
command -v taskset >/dev/null && pin="taskset -c 0"
n_kin=${IK_BENCH_N:-1000000}
n_bus=${IK_BENCH_BUS_N:-5000}
# the work: n_kin random targets solved and checked (~1.8 us of CPU each, measured here 21 Dec
# 2026, slowed by the share of a core a short probe gets), then n_bus round trips through hhr-ik
# (~0.3 ms apart + the round trip, ~0.7 ms each here) after its start
read -r slow why < <(python -c 'from hhr.benchtime import cpu_slowdown; print(*cpu_slowdown())')
state=$(mktemp)
trap 'rm -f "$state"' EXIT
quick=()
[ "$n_kin" -gt 100000 ] && quick=(--quick "make bench-ik IK_BENCH_N=100000 IK_BENCH_BUS_N=1000")
python -m hhr.benchtime start "$state" ik "$n_kin targets at ~1.8 us of CPU each ($why), $n_bus bus round trips at ~0.7 ms" \
  "${quick[@]}" kin="$(python -c "print($n_kin * 1.8e-6 * $slow + 1)")" bus="$(python -c "print($n_bus * 0.7e-3 + 3)")"
$pin hhr-ik-bench kin --config config/robots/five_axis.toml --n "$n_kin" --dump build/bench/ik_workspace.csv
python -m hhr.benchtime done "$state"

# Bus latency: a private port so nothing else on the machine interferes.
if ! ip route show 2>/dev/null | grep -q '^239.255.0.0/16 dev lo'; then
  if [ "$(id -u)" -eq 0 ]; then ip link set lo multicast on && ip route add 239.255.0.0/16 dev lo; fi
fi
export LCM_DEFAULT_URL="udpm://239.255.76.67:$(( 30000 + $$ % 1000 ))?ttl=0"
# BENCH_IK_FIFO=1 runs hhr-ik and the client with SCHED_FIFO on one shared core
# (taskset + chrt, needs root), as a rig would on a busy machine: the wake-ups
# then need no cross-core interrupt and no other process can delay them. The
# default is ordinary scheduling, unpinned.
rt=""
[ "${BENCH_IK_FIFO:-0}" = 1 ] && rt="taskset -c $(( $(nproc) - 1 )) chrt -f 50"
$rt hhr-ik --robot five_axis --config config/robots/five_axis.toml &
ik_pid=$!
trap 'kill $ik_pid 2>/dev/null || true; wait $ik_pid 2>/dev/null || true; rm -f "$state"' EXIT
$rt hhr-ik-bench bus --n "$n_bus" --robot five_axis
python -m hhr.benchtime done "$state"

if [ $plot = 1 ]; then
  python c_modules/ik/plot_workspace.py build/bench/ik_workspace.csv config/robots/five_axis.toml docs/ik_workspace.png
fi
