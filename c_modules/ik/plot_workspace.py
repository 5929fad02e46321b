"""Plot the five-axis robot's reachable platform region (bench/ik.sh --plot).

Input: the CSV grid that `hhr-ik-bench kin --dump` writes (delta IK status on
the planes y_D = 0 and x_D = 0 of the delta frame) and the robot config (for
the workspace sphere). Output: a small PNG.
"""
from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

STATUS = ["reachable", "unreachable", "alpha limit", "parallelogram limit", "singular"]
COLOURS = ["#4caf50", "#ffffff", "#ff9800", "#2196f3", "#9c27b0"]


def main(csv: str, cfg: str, out: str) -> int:
    d = np.genfromtxt(csv, delimiter=",", names=True, dtype=None, encoding=None)
    c = tomllib.loads(Path(cfg).read_text())
    centre, radius = np.array(c["workspace"]["centre_m"]), c["workspace"]["radius_m"]
    fig, axes = plt.subplots(1, 2, figsize=(8, 4.6), sharey=True)
    for ax, plane, label, cu in zip(axes, ["xz", "yz"], ["x_D (mm, body down)", "y_D (mm, body left)"],
                                    [centre[0], centre[1]]):
        sel = d[d["plane"] == plane]
        u, z, st = sel["u_m"] * 1e3, sel["z_m"] * 1e3, sel["status"]
        nu, nz = len(np.unique(u)), len(np.unique(z))
        img = st.reshape(nu, nz).T
        ax.imshow(img, origin="lower", extent=[u.min(), u.max(), z.min(), z.max()],
                  cmap=ListedColormap(COLOURS), vmin=-0.5, vmax=len(COLOURS) - 0.5, interpolation="nearest")
        t = np.linspace(0, 2 * np.pi, 200)
        ax.plot(cu * 1e3 + radius * 1e3 * np.cos(t), centre[2] * 1e3 + radius * 1e3 * np.sin(t), "k-", lw=1.2)
        ax.plot([cu * 1e3], [centre[2] * 1e3], "k+")
        ax.set_xlabel(label)
        ax.set_aspect("equal")
        ax.set_title("plane y_D = 0" if plane == "xz" else "plane x_D = 0", fontsize=9)
    axes[0].set_ylabel("z_D (mm, ahead of the delta base)")
    handles = [plt.Rectangle((0, 0), 1, 1, fc=col, ec="0.5") for col in COLOURS]
    handles.append(plt.Line2D([0], [0], color="k", lw=1.2))
    fig.legend(handles, STATUS + [f"workspace sphere R = {radius * 1e3:.0f} mm"], loc="lower center", ncol=3,
               fontsize=8, frameon=False)
    fig.suptitle("Five-axis robot: platform positions the delta's joint limits allow", fontsize=10)
    fig.tight_layout(rect=(0, 0.14, 1, 1))
    fig.savefig(out, dpi=80)
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] in ("-h", "--help"):
        print("usage: plot_workspace.py GRID.csv five_axis.toml OUT.png")
        sys.exit(0 if len(sys.argv) > 1 and sys.argv[1] in ("-h", "--help") else 2)
    sys.exit(main(*sys.argv[1:]))
