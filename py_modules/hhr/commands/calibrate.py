"""``hhr calibrate ...``: calibration commands, one subcommand each.

``hhr calibrate single-axis MEASUREMENTS.toml`` finds the single-axis robot's
nozzle frame from marker measurements (thesis eq. 3.1-3.7, or the SVD method
of ch. 4.2 with ``--method svd``) and prints the ``[nozzle]`` table for
config/robots/single_axis.toml. Other calibrations (e.g. ``camera``) add
themselves to the same group from their own command module, in any import
order::

    from hhr.commands.calibrate import calibration_group

    def register(subparsers):
        p = calibration_group(subparsers).add_parser("camera", help="...")
        p.set_defaults(func=run_camera)
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

_GROUP_ATTR = "_hhr_calibrate_group"   # on the top-level subparsers: its calibrate group

MEASUREMENT_FORMAT = """\
Measurement file (TOML), --method markers (eq. 3.1-3.7):
  x_markers_m = [[x, y, z], [x, y, z]]   # rear and front marker of the fore-aft rod, constellation frame
  [[nozzle]]                             # one table per reading, >= 2 gantry positions
  gantry_m = -0.1                        # commanded gantry position (optional: else first half bottom, rest top)
  marker_world_m = [x, y, z]             # the loose marker held at the nozzle, world frame
  constellation_pos_m = [x, y, z]        # the constellation pose reported with it
  constellation_quat_wxyz = [w, x, y, z]
--method svd (ch. 4.2):
  constellation_m = [[x, y, z], ...]     # markers in the constellation frame
  meaningful_m = [[x, y, z], ...]        # the same markers, same order, in the nozzle frame (CAD or measured)
"""


def calibration_group(subparsers) -> argparse._SubParsersAction:
    """The ``hhr calibrate`` subcommand group of this ``hhr`` parser, created on first use."""
    # kept on the parser itself, not in a table keyed by id(): a later parser can get a
    # garbage-collected one's id, and was then handed that parser's group (conflicting subparser)
    group = getattr(subparsers, _GROUP_ATTR, None)
    if group is None:
        p = subparsers.add_parser("calibrate", help="calibrate a robot or sensor frame",
                                  description="Calibration commands (run `hhr calibrate NAME --help`).")
        p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
        group = p.add_subparsers(dest="calibration", metavar="NAME")
        setattr(subparsers, _GROUP_ATTR, group)
    return group


def register(subparsers) -> None:
    sa = calibration_group(subparsers).add_parser(
        "single-axis", help="nozzle frame of the single-axis spray robot from marker measurements",
        description=__doc__.split("\n\n")[1] + "\n\n" + MEASUREMENT_FORMAT,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sa.add_argument("measurements", help="TOML file of marker measurements (format below)")
    sa.add_argument("--method", choices=["markers", "svd"], default="markers",
                    help="markers: eq. 3.1-3.7 (default); svd: ch. 4.2 for any marker set")
    sa.add_argument("--write", metavar="CONFIG",
                    help="also replace the [nozzle] table of this single_axis.toml in place")
    sa.set_defaults(func=run_single_axis)


def _arr(d: dict, key: str, shape, where: str) -> np.ndarray:
    if key not in d:
        raise ValueError(f"{where}: missing key {key!r}")
    try:
        a = np.asarray(d[key], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}.{key}: expected numbers, got {d[key]!r}") from None
    if shape is not None and (a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape))):
        raise ValueError(f"{where}.{key}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where}.{key}: non-finite value")
    return a


def calibrate_single_axis(data: dict, method: str, where: str = "measurements"):
    """The nozzle frame in the constellation (body) frame from a parsed measurement file."""
    from hhr.kinematics import nozzle_frame_from_markers, svd_alignment
    from hhr.rotation import pose_to_matrix

    if method == "svd":
        a = _arr(data, "constellation_m", (None, 3), where)
        b = _arr(data, "meaningful_m", (None, 3), where)
        T_noz_con, rms = svd_alignment(a, b)
        return np.linalg.inv(T_noz_con), rms, None
    xm = _arr(data, "x_markers_m", (2, 3), where)
    rows = data.get("nozzle")
    if not isinstance(rows, list) or len(rows) < 2:
        raise ValueError(f"{where}: need at least two [[nozzle]] readings")
    G, T, s = [], [], []
    for i, r in enumerate(rows):
        w = f"{where}.nozzle[{i}]"
        G.append(_arr(r, "marker_world_m", (3,), w))
        T.append(pose_to_matrix(_arr(r, "constellation_pos_m", (3,), w), _arr(r, "constellation_quat_wxyz", (4,), w)))
        if "gantry_m" in r:
            s.append(float(_arr(r, "gantry_m", (), w)))
    if s and len(s) != len(rows):
        raise ValueError(f"{where}: give gantry_m in every [[nozzle]] reading or in none")
    res = nozzle_frame_from_markers(xm[0], xm[1], np.array(G), np.array(T), s or None)
    return res.T_con_frame, res.rms_m, res.stroke_m


def nozzle_table(T: np.ndarray) -> str:
    from hhr.rotation import matrix_to_rpy_deg
    t = T[:3, 3]
    rpy = matrix_to_rpy_deg(T[:3, :3])
    fmt = lambda v: "[" + ", ".join(f"{x:.6f}" for x in v) + "]"  # noqa: E731
    return f"[nozzle]\ntranslation_m = {fmt(t)}\nrpy_deg = {fmt(rpy)}\n"


def _replace_table(text: str, table: str) -> str:
    lines = text.splitlines(keepends=True)
    out, skipping, done = [], False, False
    for ln in lines:
        s = ln.strip()
        if s.startswith("["):
            if s == "[nozzle]":
                skipping, done = True, True
                out.append(table)
                continue
            skipping = False
        if not skipping:
            out.append(ln)
    if not done:
        out.append("\n" + table)
    return "".join(out)


def run_single_axis(args) -> int:
    path = Path(args.measurements)
    try:
        data = tomllib.loads(path.read_text())
        T, rms, stroke = calibrate_single_axis(data, args.method, str(path))
    except FileNotFoundError:
        print(f"hhr calibrate single-axis: {path}: no such file", file=sys.stderr)
        return 1
    except (tomllib.TOMLDecodeError, ValueError) as e:
        print(f"hhr calibrate single-axis: {path}: {e}" if not str(e).startswith(str(path)) else
              f"hhr calibrate single-axis: {e}", file=sys.stderr)
        return 1
    table = nozzle_table(T)
    print(f"# {args.method} method, rms residual {rms * 1e3:.3f} mm"
          + (f", measured stroke {stroke * 1e3:.1f} mm" if stroke is not None else ""))
    print(table, end="")
    if args.write:
        cfg = Path(args.write)
        try:
            cfg.write_text(_replace_table(cfg.read_text(), table))
        except OSError as e:
            print(f"hhr calibrate single-axis: cannot update {cfg}: {e}", file=sys.stderr)
            return 1
        print(f"# wrote [nozzle] into {cfg}")
    return 0
