"""Images of paint on a target in the colours of thesis ch. 7.2.1 (matplotlib).

Target cells: blue (needs paint) -> green (at the required density) -> red
(overdosed by one more full dose). Cells outside the target: white -> red as
they receive one typical dose.
"""
from __future__ import annotations

import numpy as np

from .mesh import Target

BLUE, GREEN, RED, WHITE = (np.array(c, float) for c in ((0.1, 0.3, 0.95), (0.1, 0.8, 0.2), (0.9, 0.1, 0.1), (1, 1, 1)))


def face_colours(paint: np.ndarray, required: np.ndarray) -> np.ndarray:
    """(F,3) RGB in [0,1] for each cell."""
    paint = np.asarray(paint, float)
    req = np.asarray(required, float)
    out = np.empty((len(paint), 3))
    inside = req > 0
    r = np.where(inside, paint / np.where(inside, req, 1.0), 0.0)
    fill = np.clip(r, 0, 1)[:, None]
    over = np.clip(r - 1, 0, 1)[:, None]
    col_in = np.where(r[:, None] <= 1, BLUE + (GREEN - BLUE) * fill, GREEN + (RED - GREEN) * over)
    col_out = WHITE + (RED - WHITE) * np.clip(paint, 0, 1)[:, None]
    out[:] = np.where(inside[:, None], col_in, col_out)
    return out


def prepare() -> None:
    """Import matplotlib now (3 s at load 9 here), so a render at exit fits in the stop window."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.collections  # noqa: F401
    import matplotlib.pyplot  # noqa: F401


def render(target: Target, paint: np.ndarray, path: str, view_dir=(1.0, 0.0, 0.0), up=(0.0, 0.0, 1.0),
           title: str = "", metrics: dict | None = None) -> None:
    """Write a PNG of the target seen along ``view_dir`` (world), faces painted by face_colours."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    d = np.asarray(view_dir, float) / np.linalg.norm(view_dir)
    u = np.cross(d, np.asarray(up, float))          # the viewer's right
    u /= np.linalg.norm(u)
    v = np.cross(u, d)                              # the viewer's up
    facing = target.normals @ d < 0
    idx = np.nonzero(facing)[0]
    depth = target.centroids[idx] @ d
    idx = idx[np.argsort(-depth)]                  # painter's order: far first
    tri = target.vertices[target.faces[idx]]
    xy = np.stack([tri @ u, tri @ v], axis=-1)
    cols = face_colours(paint, target.required)[idx]
    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    ax.set_facecolor((0.55, 0.55, 0.6))             # grey, so white (clean, off-target) cells show
    ax.add_collection(PolyCollection(list(xy), facecolors=cols, edgecolors=cols, linewidths=0.2))
    ax.set_xlim(xy[..., 0].min(), xy[..., 0].max())
    ax.set_ylim(xy[..., 1].min(), xy[..., 1].max())
    ax.set_aspect("equal")
    ax.set_xlabel("m")
    if metrics:
        title = (title + "\n" if title else "") + "  ".join(f"{k} {v:.3g}" for k, v in metrics.items())
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def render_density_map(dmap, cfg, path: str, levels=None, title: str = "") -> None:
    """Fig. 6.1: the required density over gantry x time, with a path drawn on it."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    g = np.linspace(-cfg.gantry_span_m / 2, cfg.gantry_span_m / 2, 120)
    t = dmap.t
    img = dmap(g[:, None], t[None, :])
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=110)
    ax.imshow(np.maximum(img, 0), origin="lower", aspect="auto", cmap="gray",
              extent=(float(t[0]), float(t[-1]), float(g[0]), float(g[-1])))
    if levels is not None:
        ax.plot(np.arange(len(levels["pos"])) * cfg.step_s, levels["pos"], "c-o", ms=3)
    ax.set_xlabel("time, s")
    ax.set_ylabel("gantry, m")
    ax.set_title(title or "required paint density d(g, t)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
