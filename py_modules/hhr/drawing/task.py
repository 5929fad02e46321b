"""The strategic plan: the set of lines to draw (thesis ch. 8.2), from SVG or text.

A task is a list of :class:`Line` on a :class:`WorkPlane`. Every line keeps its
own type and native parametrisation (straight line, quadratic or cubic Bézier,
elliptical arc, polyline) and an arc-length table, so progress along it is
tracked as a *fraction of its length* from each end (eq. 8.3-8.4):

* start completion ``s``: the part ``[0, s]`` has been drawn from the start;
* end completion ``e``: the part ``[1 - e, 1]`` has been drawn from the end.

Note: eq. 8.4 as printed reads ``P_ec = P_end - e (P_start - P_end)``; the sign
must be ``+`` for ``P_ec`` to move from the end toward the start, which is what
is implemented. The remaining (undrawn) part is always ``[s, 1 - e]``, so a line
left partly drawn is split: its two remaining ends are re-entered in the octree.

Coordinates: a line lives in the work plane's 2-D frame (metres, x right, y up);
``WorkPlane.to_world`` maps plane points to the world frame (z up).
"""
from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

KINDS = ("line", "quad", "cubic", "arc", "polyline")

#: the thesis's four study phrases (ch. 8.4.1): two words on two lines, left-aligned
PHRASES = ("Atropa Belladonna", "Abrus Precatorius", "Nicotiana Tabacum", "Argemone Mexicana")

# Samples of the native parameter in the arc-length table of a curved line. A
# cubic in a 0.1 m drawing sampled at 128 chords has a length error below 1e-6 m
# and a position error of the fraction->point map well below 0.1 mm.
_TABLE_SAMPLES = 128


@dataclass
class Line:
    """One line of the task, in plane coordinates (m).

    ``kind`` says how ``ctrl`` is read:
    line: [P0, P1]; quad: [P0, C, P1]; cubic: [P0, C1, C2, P1];
    polyline: its vertices; arc: [centre, a, b] with the point at angle t being
    ``centre + a cos t + b sin t`` (a, b conjugate semi-diameters, so an arc
    under any affine transform is exact) for t from ``theta0`` to ``theta0 + sweep``.
    """
    kind: str
    ctrl: np.ndarray            # (m, 2) float
    theta0: float = 0.0         # arc only, rad
    sweep: float = 0.0          # arc only, rad (signed)
    source: str = ""            # where it came from (svg element id / glyph), for humans
    _u: np.ndarray = field(init=False, repr=False)
    _s: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown line kind {self.kind!r} (known: {', '.join(KINDS)})")
        self.ctrl = np.asarray(self.ctrl, dtype=float).reshape(-1, 2)
        need = {"line": 2, "quad": 3, "cubic": 4, "arc": 3}.get(self.kind)
        if need is not None and len(self.ctrl) != need:
            raise ValueError(f"a {self.kind} needs {need} control points, got {len(self.ctrl)}")
        if self.kind == "polyline" and len(self.ctrl) < 2:
            raise ValueError("a polyline needs at least 2 vertices")
        if not np.all(np.isfinite(self.ctrl)):
            raise ValueError("line control points must be finite")
        if self.kind in ("line", "polyline"):
            # exact: arc length is piecewise linear in the vertex parameter
            n = len(self.ctrl)
            self._u = np.linspace(0.0, 1.0, n)
            d = np.linalg.norm(np.diff(self.ctrl, axis=0), axis=1)
        else:
            self._u = np.linspace(0.0, 1.0, _TABLE_SAMPLES + 1)
            d = np.linalg.norm(np.diff(self.eval(self._u), axis=0), axis=1)
        self._s = np.concatenate([[0.0], np.cumsum(d)])

    # --- native parametrisation -------------------------------------------
    def eval(self, u) -> np.ndarray:
        """Points at native parameters ``u`` in [0, 1]: shape (len(u), 2) (or (2,) for a scalar)."""
        scalar = np.ndim(u) == 0
        u = np.atleast_1d(np.asarray(u, dtype=float))[:, None]
        c = self.ctrl
        if self.kind == "line":
            p = (1 - u) * c[0] + u * c[1]
        elif self.kind == "quad":
            p = (1 - u) ** 2 * c[0] + 2 * (1 - u) * u * c[1] + u ** 2 * c[2]
        elif self.kind == "cubic":
            p = ((1 - u) ** 3 * c[0] + 3 * (1 - u) ** 2 * u * c[1]
                 + 3 * (1 - u) * u ** 2 * c[2] + u ** 3 * c[3])
        elif self.kind == "arc":
            t = self.theta0 + u * self.sweep
            p = c[0] + np.cos(t) * c[1] + np.sin(t) * c[2]
        else:  # polyline: vertex i at u = i / (n - 1)
            n = len(c)
            x = np.clip(u[:, 0], 0.0, 1.0) * (n - 1)
            i = np.minimum(x.astype(int), n - 2)
            w = (x - i)[:, None]
            p = (1 - w) * c[i] + w * c[i + 1]
        return p[0] if scalar else p

    # --- arc-length parametrisation -----------------------------------------
    @property
    def length(self) -> float:
        return float(self._s[-1])

    def u_at(self, frac):
        """Native parameter at a fraction of the length (monotone, exact at the ends)."""
        if self.length <= 0:
            return np.asarray(frac, dtype=float)
        return np.interp(np.asarray(frac, dtype=float) * self.length, self._s, self._u)

    def point_at(self, frac) -> np.ndarray:
        """Point at a fraction ``frac`` (0..1) of the length from the start."""
        return self.eval(self.u_at(frac))

    def sample(self, f0: float, f1: float, step_m: float) -> np.ndarray:
        """Points from fraction ``f0`` to ``f1`` spaced at most ``step_m`` apart: (m, 2)."""
        n = max(1, int(math.ceil(abs(f1 - f0) * self.length / step_m)))
        return self.point_at(np.linspace(f0, f1, n + 1))

    @property
    def start(self) -> np.ndarray:
        return self.eval(0.0)

    @property
    def end(self) -> np.ndarray:
        return self.eval(1.0)


@dataclass
class WorkPlane:
    """Where the drawing lies in the world: ``p_world = origin + x ex + y ey``.

    ``normal = ex x ey`` points out of the drawing surface (toward the pen); the
    pen axis sent to IK is ``-normal`` (the tool points into the surface).
    """
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ex: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    ey: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))

    def __post_init__(self):
        self.origin = np.asarray(self.origin, dtype=float).reshape(3)
        ex = np.asarray(self.ex, dtype=float).reshape(3)
        ey = np.asarray(self.ey, dtype=float).reshape(3)
        nx = np.linalg.norm(ex)
        if nx < 1e-9:
            raise ValueError("work plane x axis has zero length")
        ex = ex / nx
        ey = ey - (ey @ ex) * ex          # Gram-Schmidt: the config need not be exactly orthogonal
        ny = np.linalg.norm(ey)
        if ny < 1e-9:
            raise ValueError("work plane y axis is parallel to its x axis")
        self.ex, self.ey = ex, ey / ny

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.ex, self.ey)

    def to_world(self, p2) -> np.ndarray:
        """Plane points (..., 2) -> world points (..., 3)."""
        p2 = np.asarray(p2, dtype=float)
        return self.origin + p2[..., :1] * self.ex + p2[..., 1:2] * self.ey

    def to_plane(self, pw) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 3) -> (plane points (..., 2), height above the plane (...))."""
        d = np.asarray(pw, dtype=float) - self.origin
        return np.stack([d @ self.ex, d @ self.ey], axis=-1), d @ self.normal


@dataclass
class Task:
    """The strategic plan: the lines and the plane they are drawn on."""
    lines: list[Line]
    plane: WorkPlane = field(default_factory=WorkPlane)
    name: str = ""

    @property
    def total_length(self) -> float:
        return float(sum(l.length for l in self.lines))

    def lower_bound_s(self, draw_speed_mps: float) -> float:
        """Finish time if every line were drawn without a break: total length / drawing speed."""
        return self.total_length / draw_speed_mps

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Plane-coordinate bounding box (lo, hi) of all lines."""
        pts = np.concatenate([l.sample(0, 1, 1e-3) for l in self.lines])
        return pts.min(axis=0), pts.max(axis=0)


# --- SVG ----------------------------------------------------------------------
#: SVG user units are CSS pixels, 96 per inch: an SVG drawn in mm comes out true size
SVG_M_PER_PX = 0.0254 / 96.0


def load_svg(source, m_per_unit: float = SVG_M_PER_PX, offset_m=(0.0, 0.0),
             plane: WorkPlane | None = None, min_length_m: float = 1e-6) -> Task:
    """Load the lines of an SVG (a path, or SVG text) with ``svgelements``.

    Every drawable element (path, line, polyline, polygon, rect, circle,
    ellipse) with its transforms applied becomes lines, one per path segment,
    each keeping its type (lines, quadratic/cubic Béziers, elliptical arcs).
    SVG's y axis points down; plane y points up, so y is flipped. Segments
    shorter than ``min_length_m`` (zero-length closes) are dropped.
    """
    import svgelements as se

    if isinstance(source, (str, Path)) and not str(source).lstrip().startswith("<"):
        p = Path(source)
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such SVG file")
        text = p.read_text()
        name = p.stem
    else:
        text = str(source)
        name = "svg"
    try:
        doc = se.SVG.parse(io.StringIO(text), reify=True)
    except Exception as e:  # svgelements raises many types on bad XML
        raise ValueError(f"cannot parse SVG {name!r}: {e}") from e

    off = np.asarray(offset_m, dtype=float)

    def P(pt):  # svgelements Point (user units, y down) -> plane metres (y up)
        return np.array([pt.x * m_per_unit, -pt.y * m_per_unit]) + off

    def V(pt, c):  # a vector from centre c to point pt, in plane metres
        return np.array([(pt.x - c.x) * m_per_unit, -(pt.y - c.y) * m_per_unit])

    lines: list[Line] = []
    for el in doc.elements():
        if not isinstance(el, se.Shape) or isinstance(el, se.Group):
            continue
        path = el if isinstance(el, se.Path) else se.Path(el)
        src = el.id or type(el).__name__.lower()
        for seg in path.segments():
            if isinstance(seg, se.Move) or seg.start is None:
                continue
            if isinstance(seg, (se.Line, se.Close)):
                ln = Line("line", np.array([P(seg.start), P(seg.end)]), source=src)
            elif isinstance(seg, se.QuadraticBezier):
                ln = Line("quad", np.array([P(seg.start), P(seg.control), P(seg.end)]), source=src)
            elif isinstance(seg, se.CubicBezier):
                ln = Line("cubic", np.array([P(seg.start), P(seg.control1), P(seg.control2), P(seg.end)]),
                          source=src)
            elif isinstance(seg, se.Arc):
                # svgelements keeps centre and the two conjugate semi-axis end points
                # (prx, pry) exact under transforms; its own point()/length() are wrong
                # under skewing transforms, so the arc is evaluated here from them.
                c = seg.center
                a, b = V(seg.prx, c), V(seg.pry, c)
                d = V(seg.start, c)
                cs = np.linalg.solve(np.column_stack([a, b]), d)
                ln = Line("arc", np.array([P(c), a, b]), theta0=float(math.atan2(cs[1], cs[0])),
                          sweep=float(seg.sweep), source=src)
                # the y flip is a reflection: it maps a, b and the sweep consistently,
                # so the start point is unchanged; check the end lands where SVG says
                if np.linalg.norm(ln.end - P(seg.end)) > 1e-6 * max(1.0, ln.length):
                    raise ValueError(f"SVG {name!r}: arc in {src} does not end at its end point")
            else:
                continue
            if ln.length >= min_length_m:
                lines.append(ln)
    if not lines:
        raise ValueError(f"SVG {name!r} has no drawable lines")
    return Task(lines, plane or WorkPlane(), name)


# --- text in a single-stroke Hershey font ---------------------------------------
# Hershey "futural" metrics: cap line at y = -12, base line at y = 9 (font units, y down)
_CAP, _BASE = -12.0, 9.0


def text_task(text: str, cap_height_m: float = 0.05, line_spacing: float = 1.6,
              font: str = "futural", plane: WorkPlane | None = None,
              origin_m=(0.0, 0.0)) -> Task:
    """Render ``text`` in a single-stroke Hershey font; each stroke becomes one polyline.

    Lines of text (split at newlines) are left-aligned; the first line's
    baseline is at ``origin_m``, following lines go down (-y) by
    ``line_spacing * cap_height_m``.
    """
    from HersheyFonts import HersheyFonts

    if cap_height_m <= 0:
        raise ValueError("cap_height_m must be > 0")
    hf = HersheyFonts()
    if font not in hf.default_font_names:
        raise ValueError(f"unknown Hershey font {font!r} (have: {', '.join(hf.default_font_names)})")
    hf.load_default_font(font)
    k = cap_height_m / (_BASE - _CAP)
    ox, oy = origin_m
    lines: list[Line] = []
    for row, txt in enumerate(text.split("\n")):
        y0 = oy - row * line_spacing * cap_height_m
        for stroke in hf.strokes_for_text(txt):
            pts = np.array([[ox + x * k, y0 - (y - _BASE) * k] for x, y in stroke])
            keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12])
            pts = pts[keep]
            if len(pts) < 2:
                continue
            lines.append(Line("polyline" if len(pts) > 2 else "line", pts, source=txt))
    if not lines:
        raise ValueError(f"text {text!r} has nothing to draw")
    return Task(lines, plane or WorkPlane(), text.replace("\n", " "))


def phrase_task(phrase: str, cap_height_m: float = 0.05, **kw) -> Task:
    """One of the thesis's phrases (or any two words): first word on line one, the rest on line two."""
    words = phrase.split()
    if not words:
        raise ValueError("empty phrase")
    text = words[0] + ("\n" + " ".join(words[1:]) if len(words) > 1 else "")
    t = text_task(text, cap_height_m, **kw)
    t.name = phrase
    return t


# --- progress along one line (eq. 8.3-8.4) ---------------------------------------
@dataclass
class Progress:
    """Start and end completion of one line, as fractions of its length."""
    s: float = 0.0   # drawn from the start: [0, s]
    e: float = 0.0   # drawn from the end: [1 - e, 1]

    # below this remaining fraction (or 0.1 um of a 1 m line) the line counts as done
    EPS = 1e-7

    @property
    def completed(self) -> bool:
        return self.s + self.e >= 1.0 - self.EPS

    @property
    def remaining(self) -> tuple[float, float]:
        """The undrawn interval [a, b] in fractions of the length."""
        return self.s, max(self.s, 1.0 - self.e)

    def advance(self, from_start: bool, frac: float) -> None:
        """Draw ``frac`` more of the line from its start end (or its end end)."""
        if frac < 0:
            raise ValueError("progress only grows")
        room = max(0.0, 1.0 - self.s - self.e)
        frac = min(frac, room)
        if from_start:
            self.s += frac
        else:
            self.e += frac
