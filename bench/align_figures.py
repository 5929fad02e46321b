"""Figures for py_modules/hhr/ar/README.md.

    make bench-align | tee /tmp/align.jsonl
    .venv/bin/python bench/align_figures.py /tmp/align.jsonl py_modules/hhr/ar/figures

1. accuracy.png: errors of both transforms against the number of pairs, hhr vs OpenCV
   (from the bench's JSON lines).
2. tracking.png: the world offset while the headset's world drifts (30 mm/min,
   10 mrad/min, faster than the bench's so it shows): the single-pair estimate of
   eq. 4.15, the thesis's filter (f = 0.01), and the calibration left alone.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hhr.ar.align import (AlignerParams, Interpolator, OnlineAligner, make_T, transform_error,  # noqa: E402
                          world_offset)
from hhr.ar.sim import WalkParams, simulate  # noqa: E402


def accuracy(lines, out: Path):
    rows = [json.loads(l) for l in lines if l.strip().startswith("{")]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    style = {"hhr": ("C0", "o"), "shah": ("C1", "s"), "li": ("C2", "^")}
    for m, (c, mk) in style.items():
        r = sorted((x for x in rows if x["method"] == m), key=lambda x: x["samples"])
        n = [x["samples"] for x in r]
        axes[0].loglog(n, [x["world_pos_mm"] for x in r], color=c, marker=mk, label=f"{m} world")
        axes[0].loglog(n, [x["marker_pos_mm"] for x in r], color=c, marker=mk, ls="--", label=f"{m} marker")
        axes[1].loglog(n, [x["world_rot_mrad"] for x in r], color=c, marker=mk, label=f"{m} world")
        axes[1].loglog(n, [x["marker_rot_mrad"] for x in r], color=c, marker=mk, ls="--", label=f"{m} marker")
    for ax, unit, target in ((axes[0], "mm", 1.0), (axes[1], "mrad", 2.0)):
        ax.axhline(target, color="grey", lw=0.8, ls=":")
        ax.set_xlabel("pose pairs")
        ax.set_ylabel(f"median error, {unit}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_title("position")
    axes[1].set_title("rotation")
    axes[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "accuracy.png", dpi=80)


def tracking(out: Path):
    rec = simulate(60.0, seed=5, params=WalkParams(vo_drift_m_per_min=0.03, vo_drift_rad_per_min=0.01))
    dut = OnlineAligner(AlignerParams(n_samples=500))
    p = rec.walk.p
    ev = sorted([(t + p.mocap_latency_s, 0, k) for k, t in enumerate(rec.mocap.t_s)] +
                [(t - p.time_offset_s + p.vo_latency_s, 1, k) for k, t in enumerate(rec.vo.t_s)])
    mocap_at = Interpolator(rec.mocap)
    t_s, filt, raw, frozen = [], [], [], []
    cal = None
    for _, kind, k in ev:
        if kind == 0:
            evs = dut.add_mocap(rec.mocap.t_s[k], rec.mocap.pos[k], rec.mocap.quat[k])
        else:
            evs = dut.add_vo(rec.vo.t_s[k], rec.vo.pos[k], rec.vo.quat[k])
        for kind2, payload in evs:
            if kind2 == "calibrated":
                cal = payload
            if kind2 == "updated":
                t_bus, T_hat = payload
                truth = rec.walk.T_mw_hw(t_bus)
                j = int(np.argmin(np.abs(rec.vo.t_s - dut.time_offset_s - t_bus)))   # its headset pose
                P_h = make_T(rec.vo.rot[j], rec.vo.pos[j])
                p_r, R_r = mocap_at(np.array([t_bus]))
                P_r = make_T(R_r[0], p_r[0])
                t_s.append(t_bus)
                filt.append(transform_error(T_hat, truth))
                raw.append(transform_error(world_offset(P_h, P_r, dut.T_marker), truth))
                frozen.append(transform_error(cal.T_world, truth))
    t_s = np.array(t_s)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharex=True)
    for i, unit in enumerate(("mm", "mrad")):
        ax = axes[i]
        ax.plot(t_s, np.array(raw)[:, i] * 1e3, color="0.7", lw=0.5, label="eq. 4.15, one pair")
        ax.plot(t_s, np.array(frozen)[:, i] * 1e3, color="C3", label="calibration only")
        ax.plot(t_s, np.array(filt)[:, i] * 1e3, color="C0", label="filtered, f = 0.01")
        ax.set_xlabel("time, s")
        ax.set_ylabel(f"world offset error, {unit}")
        ax.grid(True, alpha=0.3)
    axes[0].set_title("position")
    axes[1].set_title("rotation")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "tracking.png", dpi=80)


def main(argv):
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    out = Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    accuracy(Path(argv[0]).read_text().splitlines(), out)
    tracking(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
