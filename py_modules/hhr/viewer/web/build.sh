#!/usr/bin/env bash
# Build the viewer page into BUILD/viewer/web/dist (called by `make build`).
# npm ci installs three and esbuild from package-lock.json into the build tree
# (again only when the lock changes); esbuild bundles src/ into one offline file.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=$(mkdir -p "${1:-build}" && cd "${1:-build}" && pwd)
out=$build/viewer/web
command -v npm >/dev/null || { echo "viewer: npm not found (Debian package nodejs, tools/apt-packages.txt)" >&2; exit 1; }
mkdir -p "$out/dist"
if ! cmp -s "$here/package-lock.json" "$out/package-lock.json" || [ ! -x "$out/node_modules/.bin/esbuild" ]; then
  echo "viewer: npm ci (three, esbuild) into $out"
  cp "$here/package.json" "$here/package-lock.json" "$out/"
  # --ignore-scripts: esbuild's postinstall only re-checks its binary, which the
  # platform package from the lock file already provides
  (cd "$out" && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error)
fi
NODE_PATH=$out/node_modules "$out/node_modules/.bin/esbuild" "$here/src/main.js" --bundle --format=esm \
  --target=es2020 --minify --sourcemap --log-level=warning --outfile="$out/dist/viewer.js"
cp "$here/index.html" "$here/viewer.css" "$out/dist/"
