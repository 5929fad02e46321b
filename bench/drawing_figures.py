"""Figures of py_modules/hhr/drawing/README.md: who plans changes the order.

python bench/drawing_figures.py [--out DIR]  (default: py_modules/hhr/drawing/figures)
"""
from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hhr.drawing.config import load_config  # noqa: E402
from hhr.sim.drawing import simulate  # noqa: E402
from hhr.sim.person import EXPERT  # noqa: E402
from hhr.drawing.store import LineStore  # noqa: E402
from hhr.drawing.task import phrase_task  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=str(ROOT / "py_modules" / "hhr" / "drawing" / "figures"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = load_config(ROOT / "config" / "drawing.toml")
    phrase = "Atropa Belladonna"
    task = phrase_task(phrase, cfg.task.cap_height_m, plane=cfg.plane())
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.4), constrained_layout=True)
    for ax, mode in zip(axes, ("robot", "user")):
        trace = []
        r = simulate(task, cfg.planner_for(mode), EXPERT, seed=0, trace=trace)
        t = np.array([x[0] for x in trace])
        tip2, _ = task.plane.to_plane(np.array([x[1] for x in trace]))
        c2, _ = task.plane.to_plane(np.array([x[3] for x in trace]))
        on = np.array([x[2] for x in trace])
        for ln in task.lines:
            p = ln.sample(0, 1, 1e-3)
            ax.plot(p[:, 0], p[:, 1], color="0.85", lw=4, zorder=1)
        sc = ax.scatter(tip2[on, 0], tip2[on, 1], c=t[on], s=1.5, cmap="viridis", zorder=3)
        ax.plot(tip2[~on, 0], tip2[~on, 1], ",", color="tab:red", zorder=2, alpha=0.4)
        ax.plot(c2[:, 0], c2[:, 1], color="tab:orange", lw=0.6, alpha=0.7, zorder=2, label="reach centre (hand)")
        circ = plt.Circle(c2[len(c2) // 3], cfg.planner.reach_radius_m, fill=False, color="tab:orange", ls="--")
        ax.add_patch(circ)
        ax.set_aspect("equal")
        ax.set_title(f"{mode} control, simulated expert: {r.finish_s:.1f} s vs lower bound "
                     f"{r.lower_bound_s:.1f} s ({r.finish_s / r.lower_bound_s:.3f}x)", fontsize=10)
        ax.set_xlabel("plane x (m)")
        ax.set_ylabel("plane y (m)")
        ax.legend(loc="lower right", fontsize=8)
        fig.colorbar(sc, ax=ax, label="time drawn (s)")
    fig.savefig(out / "order.png", dpi=80)
    # the sparse heatmap half way through a robot-control run
    store = LineStore(task)
    for i in range(store.n):
        if np.mean(store.task.lines[i].sample(0, 1, 1e-3)[:, 0]) > 0.2:
            store.progress[i].advance(True, 1.0)
    h, xe, ye = store.heatmap(2 * cfg.planner.reach_radius_m)
    fig, ax = plt.subplots(figsize=(8, 3.2), constrained_layout=True)
    m = ax.pcolormesh(xe, ye, h, cmap="Reds", shading="flat")
    for i, ln in enumerate(task.lines):
        p = ln.sample(0, 1, 1e-3)
        ax.plot(p[:, 0], p[:, 1], color="tab:green" if store.progress[i].completed else "k", lw=1)
    ax.set_aspect("equal")
    ax.set_title("sparse heatmap (pixel = reach diameter): remaining line length per pixel", fontsize=10)
    fig.colorbar(m, ax=ax, label="m of line")
    fig.savefig(out / "heatmap.png", dpi=80)
    print(f"wrote {out / 'order.png'} and {out / 'heatmap.png'}")


if __name__ == "__main__":
    main()
