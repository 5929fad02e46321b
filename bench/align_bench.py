"""make bench-align: the time series method against OpenCV's robot-world/hand-eye calibration.

For each number of pose pairs, on the same simulated walks (hhr.ar.sim with the
defaults of config/alignment.toml: mocap 0.2 mm / 1 mrad, headset odometry
0.5 mm / 1 mrad with 1 mm/min + 0.5 mrad/min drift, a true 20 ms clock
offset), prints one JSON line per method with the median over the walks of

* world_pos_mm / world_rot_mrad: error of T_mocap_headsetworld against the
  truth at the middle of the calibration window (the world drifts),
* marker_pos_mm / marker_rot_mrad: error of T_marker_optical,
* offset_ms: |estimated - true| clock offset (hhr only: OpenCV has none),
* solve_ms: CPU time of the solving thread (hhr: offset search + init + least
  squares; OpenCV: the calibrateRobotWorldHandEye call, OpenCV and BLAS held to
  one thread). CPU time, because the benchmark machine is shared: under a load
  of 6 on 2 cores wall times were 3-5x the CPU times, for both libraries alike.
  The median wall times are printed on stderr.

OpenCV gets exactly the pose pairs hhr used, matched at hhr's estimated clock
offset (it cannot estimate one; with the raw stamps its errors are tens of mm,
see --raw). Notes go to stderr; stdout holds only the JSON lines.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from hhr import config  # noqa: E402
from hhr.benchtime import Plan, cpu_slowdown  # noqa: E402
from hhr.ar.align import Interpolator, calibrate, inv_T, make_T, transform_error  # noqa: E402
from hhr.ar.settings import DEFAULT_CONFIG, AlignmentConfig  # noqa: E402
from hhr.ar.sim import simulate  # noqa: E402

cv2.setNumThreads(1)
CPU_PER_PAIR_S = 0.0005   # one walk's solves, CPU per pair (0.9 s for the default 1850 pairs, 21 Dec 2026)
METHODS = {"shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}


def opencv_solve(vo, mocap, pair_t, offset_s, method):
    """Both transforms by OpenCV from the pairs at headset stamps pair_t."""
    idx = np.searchsorted(vo.t_s, pair_t)
    pr, Rr = Interpolator(mocap)(pair_t - offset_s)
    Rh = vo.rot[idx]
    # eq. 4.9 inverted, T_opt_hw T_hw_mw = T_opt_marker T_marker_mw, is OpenCV's
    # cTw wTb = cTg gTb with world = headset world, cam = optical, base = mocap world,
    # gripper = marker
    A = [inv_T(make_T(Rh[i], vo.pos[idx[i]])) for i in range(len(idx))]      # cTw = P_h^-1
    B = [inv_T(make_T(Rr[i], pr[i])) for i in range(len(idx))]                # gTb = P_r^-1
    t0, c0 = time.perf_counter(), time.thread_time()
    R_bw, t_bw, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(
        [a[:3, :3] for a in A], [a[:3, 3].reshape(3, 1) for a in A],
        [b[:3, :3] for b in B], [b[:3, 3].reshape(3, 1) for b in B], method=method)
    dt, cpu = time.perf_counter() - t0, time.thread_time() - c0
    T_world = inv_T(make_T(R_bw, t_bw.ravel()))        # wTb = T_hw_mw -> T_mw_hw
    T_marker = inv_T(make_T(R_gc, t_gc.ravel()))       # cTg = T_opt_marker -> T_marker_opt
    return T_world, T_marker, cpu, dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", default="50,100,200,500,1000", help="comma-separated pair counts")
    ap.add_argument("--walks", type=int, default=7, help="simulated walks per count (median over them)")
    ap.add_argument("--seed", type=int, default=100, help="first walk's seed")
    ap.add_argument("--raw", action="store_true",
                    help="give OpenCV the pairs matched by raw stamps (no offset correction)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    args = ap.parse_args(argv)
    cfg = config.load(AlignmentConfig, DEFAULT_CONFIG, args.set)
    a, walk = cfg.align, cfg.sim
    counts = [int(x) for x in args.samples.split(",")]
    duration = max(counts) / walk.vo_hz * 1.4 + 2.0     # hold-off drops a few; margin for the search
    rows = {(m, n): [] for m in ("hhr", *METHODS) for n in counts}
    slow, why = cpu_slowdown()
    plan = Plan("align", [(f"walk {w + 1}", CPU_PER_PAIR_S * sum(counts) * slow) for w in range(args.walks)],
                f"{args.walks} walks, each solved with {sum(counts)} pairs in all by hhr and the two OpenCV "
                f"methods, ~{CPU_PER_PAIR_S * 1e3:g} ms of CPU per pair, {why}",
                quick="bench/run align --walks 2" if args.walks > 2 else "").start()
    for w in range(args.walks):
        rec = simulate(duration, seed=args.seed + w, params=walk)
        for n in counts:
            cal = calibrate(rec.vo, rec.mocap, n_samples=n, holdoff_m=a.holdoff_m, pos_sigma_m=a.pos_sigma_m,
                            rot_sigma_rad=a.rot_sigma_rad, loss=a.loss, f_scale=a.f_scale,
                            max_offset_s=a.max_offset_s, max_gap_s=a.max_gap_s,
                            min_rot_spread_rad=a.min_rot_spread_rad)
            if cal.n_samples != n:
                print(f"walk {w}: only {cal.n_samples} of {n} pairs", file=sys.stderr)
            t_mid = 0.5 * (cal.t_first_s + cal.t_last_s) - walk.time_offset_s
            T_true_w, T_true_m = rec.walk.T_mw_hw(t_mid), rec.walk.T_marker_opt
            rows["hhr", n].append((*transform_error(cal.T_world, T_true_w),
                                   *transform_error(cal.T_marker, T_true_m),
                                   abs(cal.time_offset_s - walk.time_offset_s), cal.solve_cpu_s,
                                   cal.solve_s))
            off = 0.0 if args.raw else cal.time_offset_s
            for name, m in METHODS.items():
                Tw, Tm, cpu, dt = opencv_solve(rec.vo, rec.mocap, cal.pair_t_s, off, m)
                rows[name, n].append((*transform_error(Tw, T_true_w), *transform_error(Tm, T_true_m),
                                      float("nan"), cpu, dt))
        plan.done()
    walls = []
    for n in counts:
        for m in ("hhr", *METHODS):
            med = np.median(np.array(rows[m, n]), axis=0)
            line = {"bench": "align", "method": m, "samples": n,
                    "world_pos_mm": round(med[0] * 1e3, 3), "world_rot_mrad": round(med[1] * 1e3, 3),
                    "marker_pos_mm": round(med[2] * 1e3, 3), "marker_rot_mrad": round(med[3] * 1e3, 3)}
            if m == "hhr":
                line["offset_ms"] = round(med[4] * 1e3, 3)
            line["solve_ms"] = round(med[5] * 1e3, 1)
            print(json.dumps(line, separators=(",", ":")), flush=True)
            walls.append(f"{m}@{n} {med[6] * 1e3:.0f}")
    print(f"medians over {args.walks} walks (seeds {args.seed}..{args.seed + args.walks - 1}); "
          f"OpenCV {cv2.__version__} given hhr's pairs at "
          f"{'the raw stamps' if args.raw else 'hhr-estimated offset'}; median wall ms: "
          + ", ".join(walls), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
