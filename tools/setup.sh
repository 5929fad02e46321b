#!/usr/bin/env bash
# One-time (idempotent) machine set-up: Debian packages, then the .venv with the
# pinned Python dependencies and the hhr package installed editable.
# The Makefile runs this behind a stamp file, so repeated `make` calls are fast.
set -euo pipefail
cd "$(dirname "$0")/.."

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi

mapfile -t pkgs < <(sed -e 's/#.*//' -e 's/[[:space:]]*$//' tools/apt-packages.txt | grep -v '^$')
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The viewer's page is bundled with npm. Debian's nodejs comes without npm (its
# own npm package) while NodeSource's includes it; install npm only if missing.
if ! command -v npm >/dev/null 2>&1; then
  echo "setup: installing npm"
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends npm
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
echo "setup: installing pinned Python dependencies"
.venv/bin/python -m pip install -q -r py_modules/requirements.lock
.venv/bin/python -m pip install -q --no-deps -e py_modules
echo "setup: done"
