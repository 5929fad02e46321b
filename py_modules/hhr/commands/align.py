"""``hhr align``: AR alignment offline (thesis ch. 4).

* ``hhr align calibrate LOG``: the time series method on an lcm-logger log
  (HEADSET_VO and MOCAP_HEADSET); prints both transforms, the clock offset and
  the residuals, and, when the log holds TRUTH_ALIGNMENT (a simulated run),
  the errors against the truth.
* ``hhr align points A.csv B.csv``: the SVD method on corresponding points
  (marker constellation -> model frame, or spatial anchors -> mocap world).
"""
from __future__ import annotations

import json
import os
import sys


def register(subparsers):
    p = subparsers.add_parser("align", help="AR alignment: calibrate from a log, or fit point sets",
                              description=__doc__)
    sub = p.add_subparsers(dest="align_command", metavar="SUBCOMMAND")
    c = sub.add_parser("calibrate", help="time series calibration from an lcm-logger log",
                       description="Solve the headset-world -> mocap-world and marker -> optical-centre "
                                   "transforms and the clock offset from a recorded log.")
    c.add_argument("log", help="lcm-logger log file")
    c.add_argument("--config", default=None, help="TOML config (default: config/alignment.toml)")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set align.loss=huber")
    c.add_argument("--samples", type=int, help="pose pairs to use (default: align.n_samples)")
    c.add_argument("--start", type=float, default=0.0, help="skip this many seconds of the log first")
    c.add_argument("--json", action="store_true", help="print one JSON line instead of text")
    c.add_argument("--toml", action="store_true",
                   help="also print the [align] known_* keys to skip the walk next time")
    c.set_defaults(func=cmd_calibrate)
    q = sub.add_parser("points", help="SVD method: rigid transform between corresponding points",
                       description="Fit B = R A + t to corresponding points (one 'x,y,z' row each, "
                                   "same order in both files) and print T_B_A and the residuals.")
    q.add_argument("a", help="CSV of points in frame A (e.g. the mocap constellation frame)")
    q.add_argument("b", help="CSV of the same points in frame B (e.g. the CAD model frame)")
    q.add_argument("--scale", action="store_true", help="also fit a scale (Umeyama)")
    q.set_defaults(func=cmd_points)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _load_cfg(args):
    from hhr import config
    from hhr.ar.settings import DEFAULT_CONFIG, AlignmentConfig
    return config.load(AlignmentConfig, args.config or DEFAULT_CONFIG, args.set).align


def read_log(path: str, vo_channel: str, mocap_channel: str, truth_channel: str = "TRUTH_ALIGNMENT"):
    """(vo PoseSeries, mocap PoseSeries, truth list of alignment2_t, counts) from an lcm-logger log."""
    import numpy as np

    import hhr.msgs as msgs
    from hhr.lcmlog import LogError, LogReader
    from hhr.ar.align import PoseSeries
    from hhr.ar.process import check_pose
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such log")
    try:
        log = LogReader(path)
    except LogError as e:
        raise FileNotFoundError(str(e)) from None
    rows: dict[str, tuple[list[float], list, list]] = {vo_channel: ([], [], []), mocap_channel: ([], [], [])}
    truth = []
    counts = {"events": 0, "bad": 0, "untracked": 0}
    first_error = ""
    for ev in log:
        counts["events"] += 1
        if ev.channel not in rows and ev.channel != truth_channel:
            continue
        try:
            m = msgs.decode(ev.data)
        except msgs.DecodeError as e:
            counts["bad"] += 1
            first_error = first_error or f"{ev.channel}: {e}"
            continue
        if ev.channel == truth_channel:
            if isinstance(m, msgs.alignment2_t):
                truth.append(m)
            continue
        if not isinstance(m, msgs.rigid_body_t) or check_pose(m, ev.channel):
            counts["bad"] += 1
            first_error = first_error or ((check_pose(m, ev.channel) or "") if isinstance(m, msgs.rigid_body_t)
                                          else f"{ev.channel}: a {type(m).__name__}, not a rigid_body_t")
            continue
        if not m.tracked:
            counts["untracked"] += 1
            continue
        t, p, q = rows[ev.channel]
        t.append(m.utime * 1e-6)
        p.append(m.pos)
        q.append(m.quat)
    log.close()
    report = {**counts, "problems": [str(x) for x in log.problems], "first_error": first_error}
    series = {ch: PoseSeries(np.array(t), np.array(p), np.array(q)) for ch, (t, p, q) in rows.items()}
    return series[vo_channel], series[mocap_channel], truth, report


def cmd_calibrate(args) -> int:
    from hhr.ar.align import AlignmentError, calibrate, transform_error
    from hhr.rotation import matrix_to_pose, pose_to_matrix
    from hhr.config import ConfigError
    try:
        cfg = _load_cfg(args)
    except ConfigError as e:
        print(f"hhr align calibrate: {e}", file=sys.stderr)
        return 2
    try:
        vo, mc, truth, counts = read_log(args.log, cfg.vo_channel, cfg.mocap_channel)
    except (FileNotFoundError, AlignmentError) as e:
        print(f"hhr align calibrate: {e}", file=sys.stderr)
        return 2
    for prob in counts["problems"]:
        print(f"hhr align calibrate: warning: {args.log}: damaged: {prob}", file=sys.stderr)
    if counts["bad"]:
        print(f"hhr align calibrate: skipped {counts['bad']} unusable messages, first: {counts['first_error']}",
              file=sys.stderr)
    if len(vo) == 0 or len(mc) == 0:
        print(f"hhr align calibrate: {args.log}: {len(vo)} poses on {cfg.vo_channel} and {len(mc)} on "
              f"{cfg.mocap_channel}; need both", file=sys.stderr)
        return 2
    if args.start > 0:
        vo = vo.window(vo.t_s[0] + args.start, float("inf"))
        mc = mc.window(mc.t_s[0] + args.start - cfg.max_offset_s, float("inf"))
    n = args.samples if args.samples is not None else cfg.n_samples
    try:
        cal = calibrate(vo, mc, n_samples=n, holdoff_m=cfg.holdoff_m, pos_sigma_m=cfg.pos_sigma_m,
                        rot_sigma_rad=cfg.rot_sigma_rad, loss=cfg.loss, f_scale=cfg.f_scale,
                        max_offset_s=cfg.max_offset_s, max_gap_s=cfg.max_gap_s,
                        min_rot_spread_rad=cfg.min_rot_spread_rad)
    except AlignmentError as e:
        print(f"hhr align calibrate: calibration failed: {e}", file=sys.stderr)
        return 1
    wp, wq = matrix_to_pose(cal.T_world)
    mp, mq = matrix_to_pose(cal.T_marker)
    out = {"n_samples": cal.n_samples, "world_pos": wp.tolist(), "world_quat": wq.tolist(),
           "marker_pos": mp.tolist(), "marker_quat": mq.tolist(), "time_offset_s": cal.time_offset_s,
           "residual_pos_mm": cal.residual_pos_m * 1e3, "residual_rot_mrad": cal.residual_rot_rad * 1e3,
           "inlier_fraction": cal.inlier_fraction, "solve_ms": cal.solve_s * 1e3}
    if n > cal.n_samples:
        print(f"hhr align calibrate: only {cal.n_samples} of the {n} pairs asked for are in the log",
              file=sys.stderr)
    if truth:
        t_mid_us = (0.5 * (cal.t_first_s + cal.t_last_s) - cal.time_offset_s) * 1e6
        tr = min(truth, key=lambda m: abs(m.utime - t_mid_us))
        ew = transform_error(cal.T_world, pose_to_matrix(tr.pos, tr.quat))
        em = transform_error(cal.T_marker, pose_to_matrix(tr.marker_pos, tr.marker_quat))
        out.update(world_err_mm=ew[0] * 1e3, world_err_mrad=ew[1] * 1e3, marker_err_mm=em[0] * 1e3,
                   marker_err_mrad=em[1] * 1e3, offset_err_ms=(cal.time_offset_s - tr.time_offset_s) * 1e3)
    if args.json:
        print(json.dumps(out))
    else:
        f = lambda v: ", ".join(f"{x:+.5f}" for x in v)  # noqa: E731
        print(f"pairs used           {cal.n_samples} (inliers {cal.inlier_fraction * 100:.1f} %)")
        print(f"T_mocap_headsetworld pos [{f(wp)}] m  quat(wxyz) [{f(wq)}]")
        print(f"T_marker_optical     pos [{f(mp)}] m  quat(wxyz) [{f(mq)}]")
        print(f"time offset          {cal.time_offset_s * 1e3:+.2f} ms (headset stamp minus mocap stamp)")
        print(f"residual RMS         {cal.residual_pos_m * 1e3:.3f} mm, {cal.residual_rot_rad * 1e3:.3f} mrad")
        print(f"1-sigma              world {cal.std[3:6].max() * 1e3:.3f} mm {cal.std[0:3].max() * 1e3:.3f} mrad, "
              f"marker {cal.std[9:12].max() * 1e3:.3f} mm {cal.std[6:9].max() * 1e3:.3f} mrad, "
              f"offset {cal.std[12] * 1e3:.3f} ms")
        if truth:
            print(f"error vs truth       world {out['world_err_mm']:.3f} mm {out['world_err_mrad']:.3f} mrad, "
                  f"marker {out['marker_err_mm']:.3f} mm {out['marker_err_mrad']:.3f} mrad, "
                  f"offset {out['offset_err_ms']:+.3f} ms")
    if args.toml:
        print("# [align] keys for config/alignment.toml")
        print(f"known_marker_pos = [{', '.join(f'{v:.6f}' for v in mp)}]")
        print(f"known_marker_quat = [{', '.join(f'{v:.6f}' for v in mq)}]")
        print(f"known_time_offset_s = {cal.time_offset_s:.6f}")
    return 0


def _read_points(path: str):
    import numpy as np
    try:
        P = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
    except OSError as e:
        raise ValueError(f"{path}: {e}") from None
    except ValueError as e:
        raise ValueError(f"{path}: not rows of 'x,y,z' numbers ({e})") from None
    if P.shape[1] != 3:
        raise ValueError(f"{path}: expected 3 columns (x,y,z), got {P.shape[1]}")
    return P


def cmd_points(args) -> int:
    import numpy as np

    from hhr.ar.align import AlignmentError, fit_rigid
    from hhr.rotation import matrix_to_pose
    try:
        A, B = _read_points(args.a), _read_points(args.b)
        fit = fit_rigid(A, B, with_scale=args.scale)
    except (ValueError, AlignmentError) as e:
        print(f"hhr align points: {e}", file=sys.stderr)
        return 2
    p, q = matrix_to_pose(fit.T)
    np.set_printoptions(precision=6, suppress=True)
    print("T_B_A =")
    print(fit.T)
    print(f"pos {p.tolist()}  quat(wxyz) {q.tolist()}" + (f"  scale {fit.scale:.6f}" if args.scale else ""))
    print(f"residuals (m): rms {fit.rms:.6f}, max {fit.residuals.max():.6f}")
    return 0
