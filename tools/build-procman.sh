#!/usr/bin/env bash
# Build the real procman sheriff and deputy (github.com/ashuang/procman at the
# pinned commit) into build/procman/: bin/procman-deputy, bin/procman-sheriff.
#   make procman                          # clones the pinned commit from GitHub
#   PROCMAN_SRC=path/procman.tar.gz make procman   # or a source tree / tarball
# LCM comes from the lcm wheel in .venv (liblcm, headers, lcm-gen: a small lcm.pc
# points pkg-config at them). The sheriff is procman's Python; it runs on the
# venv's Python with the system's PyGObject + Gtk 3 (it imports Gtk even with
# --no-gui; tools/apt-packages.txt: python3-gi, gir1.2-gtk-3.0).
set -euo pipefail
cd "$(dirname "$0")/.."
COMMIT=3fc4a80ac4c997328196ba10e91ca7ca8f4dbe0b
REPO_URL=https://github.com/ashuang/procman
ROOT=$PWD
OUT=$ROOT/build/procman
PY=$ROOT/.venv/bin/python
[ -x "$PY" ] || { echo "build-procman: no .venv: run make build first" >&2; exit 2; }
stamp="$COMMIT ${PROCMAN_SRC:-github} $(sha1sum "$0" | cut -c1-12)"
if [ -x "$OUT/bin/procman-deputy" ] && [ -x "$OUT/bin/procman-sheriff" ] && [ "$(cat "$OUT/stamp" 2>/dev/null)" = "$stamp" ]; then
  echo "build-procman: $OUT is procman ${COMMIT:0:7}: up to date"; exit 0
fi
rm -rf "$OUT"; mkdir -p "$OUT/src" "$OUT/pkgconfig"
if [ -n "${PROCMAN_SRC:-}" ]; then
  if [ -d "$PROCMAN_SRC" ]; then cp -a "$PROCMAN_SRC"/. "$OUT/src/"
  else tar xzf "$PROCMAN_SRC" -C "$OUT/src"; fi
  # a tarball with one top folder
  if [ ! -f "$OUT/src/CMakeLists.txt" ] && [ "$(ls "$OUT/src" | wc -l)" = 1 ]; then
    top="$OUT/src/$(ls "$OUT/src")"; mv "$top" "$OUT/src.tmp"; rmdir "$OUT/src"; mv "$OUT/src.tmp" "$OUT/src"
  fi
else
  git clone --quiet "$REPO_URL" "$OUT/src"
  git -C "$OUT/src" checkout --quiet "$COMMIT"
fi
[ -f "$OUT/src/src/deputy/procman_deputy.cpp" ] || { echo "build-procman: $OUT/src is not procman's source" >&2; exit 2; }

site=$("$PY" -c 'import lcm, pathlib; print(pathlib.Path(lcm.__file__).parents[1])')
cat > "$OUT/pkgconfig/lcm.pc" <<PC
prefix=$site
Name: lcm
Description: LCM from the lcm wheel
Version: 1.5
Requires: glib-2.0
Libs: -L\${prefix}/lib -Wl,-rpath,\${prefix}/lib -llcm
Cflags: -I\${prefix}/include
PC
export PKG_CONFIG_PATH="$OUT/pkgconfig${PKG_CONFIG_PATH:+:$PKG_CONFIG_PATH}"
export PATH="$ROOT/.venv/bin:$PATH"     # lcm-gen
# procman's cmake/lcmtypes.cmake sets policies CMake 3.x warns about; Java is not needed.
cmake -S "$OUT/src" -B "$OUT/cmake" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$OUT/install" \
      -DCMAKE_DISABLE_FIND_PACKAGE_Java=ON -DPYTHON_EXECUTABLE="$PY" -Wno-dev >"$OUT/cmake.log" 2>&1 \
  || { tail -30 "$OUT/cmake.log" >&2; exit 1; }
cmake --build "$OUT/cmake" -j2 >"$OUT/build.log" 2>&1 || { tail -30 "$OUT/build.log" >&2; exit 1; }
cmake --install "$OUT/cmake" >"$OUT/install.log" 2>&1 || { tail -30 "$OUT/install.log" >&2; exit 1; }

mkdir -p "$OUT/bin"
ln -sf "$OUT/install/bin/procman-deputy" "$OUT/bin/procman-deputy"
pydir=$(ls -d "$OUT"/install/lib/python3*/dist-packages)
gi_dir=$(/usr/bin/python3 -c 'import gi, os; print(os.path.dirname(os.path.dirname(gi.__file__)))')
cat > "$OUT/bin/procman-sheriff" <<SH
#!/bin/sh
# procman's sheriff (${COMMIT:0:7}) on the venv's Python (lcm), with the system's
# PyGObject after it on the path (Gtk, imported even with --no-gui).
PATH="$OUT/bin:\$PATH" PYTHONPATH="$pydir\${PYTHONPATH:+:\$PYTHONPATH}:$gi_dir" exec "$PY" "$OUT/install/bin/procman-sheriff" "\$@"
SH
chmod +x "$OUT/bin/procman-sheriff"
echo "$stamp" > "$OUT/stamp"
"$OUT/bin/procman-deputy" -h >/dev/null 2>&1 || true
echo "build-procman: built procman ${COMMIT:0:7} into $OUT/bin (procman-deputy, procman-sheriff)"
