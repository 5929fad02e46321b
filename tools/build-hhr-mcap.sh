#!/usr/bin/env bash
# Build and install hhr_mcap (rust_modules/hhr_mcap: the official mcap crate behind a small Python
# class, the MCAP writer of `hhr log export`) into .venv. Needs cargo (rustup's; Debian's is too old
# for pyo3) and crates.io; without cargo it says so and the export uses the mcap package's Python
# writer (same file, ~10x slower). The Makefile runs this behind a stamp on the crate's sources.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
if ! command -v cargo >/dev/null 2>&1; then
  echo "build-hhr-mcap: no cargo on PATH: hhr_mcap not built; hhr log export falls back to the mcap" \
       "package's Python writer (install Rust with rustup, then make build)" >&2
  exit 0
fi
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/$build/cargo}
rm -rf "$build/wheels"
( cd rust_modules/hhr_mcap && ../../.venv/bin/maturin build --release --locked -q -o "../../$build/wheels" \
    --interpreter ../../.venv/bin/python )
.venv/bin/python -m pip install -q --no-deps --force-reinstall "$build"/wheels/hhr_mcap-*.whl
.venv/bin/python -c 'import hhr_mcap; hhr_mcap.Writer' >/dev/null
mkdir -p .stamps && touch .stamps/hhr_mcap
echo "build-hhr-mcap: hhr_mcap installed"
