#!/usr/bin/env bash
# Every test: ctest (C/C++ and firmware) then pytest (Python and integration).
# Integration tests talk over real LCM udpm on loopback; this run gets its own
# port so parallel runs on one machine never hear each other.
set -uo pipefail
cd "$(dirname "$0")/.."

# LCM multicast on loopback needs lo to accept multicast and a route for the group.
if ! ip route show 2>/dev/null | grep -q '^239.255.0.0/16 dev lo'; then
  if [ "$(id -u)" -eq 0 ]; then
    ip link set lo multicast on && ip route add 239.255.0.0/16 dev lo
  else
    echo "run-tests: no loopback multicast route; run as root or: sudo ip route add 239.255.0.0/16 dev lo" >&2
  fi
fi

# Ports stay below the kernel's ephemeral range (32768+), where another
# program's socket could already hold the number and LCM's bind would fail.
export HHR_TEST_PORT_BASE=${HHR_TEST_PORT_BASE:-$(( 10000 + ($$ % 100) * 200 ))}
export LCM_DEFAULT_URL="udpm://239.255.76.67:${HHR_TEST_PORT_BASE}?ttl=0&recv_buf_size=4194304"
export PATH="$PWD/.venv/bin:$PWD/build/bin:$PATH"
mkdir -p test-output

status=0
echo "== ruff (py_modules/pyproject.toml [tool.ruff])"
.venv/bin/ruff check --config py_modules/pyproject.toml py_modules tests bench || status=1
echo "== mypy (py_modules/pyproject.toml [tool.mypy])"
(cd py_modules && ../.venv/bin/mypy) || status=1
echo "== ctest"
ctest --test-dir build --output-on-failure -j2 || status=1
echo "== pytest"
.venv/bin/python -m pytest tests -q -p no:cacheprovider --durations=30 "$@"
rc=$?
[ $rc -eq 0 ] || status=1
exit $status
