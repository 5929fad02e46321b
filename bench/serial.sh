#!/usr/bin/env bash
# make bench-serial: the serial link to the robot firmware (hhr-fw-sim on a pty,
# driven from LCM through hhr-serial-bridge). One JSON line per case; see
# bench/serial_bench.py for what each figure measures.
set -euo pipefail
cd "$(dirname "$0")/.."
# LCM multicast on loopback (as tools/run-tests.sh sets it up)
if ! ip route show 2>/dev/null | grep -q '^239.255.0.0/16 dev lo'; then
  if [ "$(id -u)" -eq 0 ]; then
    ip link set lo multicast on && ip route add 239.255.0.0/16 dev lo
  fi
fi
exec python bench/serial_bench.py "$@"
