"""The strategic plan: SVG and font loading, the work plane, progress from both ends."""
import math
from pathlib import Path

import numpy as np
import pytest

from hhr.drawing.task import (PHRASES, Line, Progress, WorkPlane, load_svg, phrase_task,
                              text_task)

SVG = Path(__file__).resolve().parents[3] / "data" / "svg" / "shapes.svg"
MM = 1e-3


def by_source(task):
    out = {}
    for ln in task.lines:
        out.setdefault(ln.source, []).append(ln)
    return out


def test_known_svg_gives_expected_segments_and_lengths():
    dut = load_svg(SVG)
    lines = by_source(dut)
    assert {k: [l.kind for l in v] for k, v in lines.items()} == {
        "edge": ["line"], "zig": ["line", "line"], "ring": ["arc"] * 4,
        "quad": ["quad"], "cubic": ["cubic"], "arc": ["arc"]}
    rel = 1e-4
    assert lines["edge"][0].length == pytest.approx(30 * MM, rel=rel)
    assert [l.length for l in lines["zig"]] == pytest.approx([10 * MM, 10 * MM], rel=rel)
    assert sum(l.length for l in lines["ring"]) == pytest.approx(2 * math.pi * 10 * MM, rel=rel)
    # quadratic Bézier (10,50) (20,40) (30,50): closed-form length of a parabola arc
    x = np.linspace(0, 1, 200001)[:, None]
    P = (1 - x) ** 2 * np.array([10, 50]) + 2 * (1 - x) * x * np.array([20, 40]) + x ** 2 * np.array([30, 50])
    quad_len = np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1))
    assert lines["quad"][0].length == pytest.approx(quad_len * MM, rel=rel)
    # the arc is a quarter circle r=5 scaled x2 in x: a quarter of an ellipse with axes 10, 5
    t = np.linspace(0, math.pi / 2, 200001)
    E = np.column_stack([10 * np.cos(t), 5 * np.sin(t)])
    assert lines["arc"][0].length == pytest.approx(np.sum(np.linalg.norm(np.diff(E, axis=0), axis=1)) * MM, rel=rel)
    # transforms applied and y flipped (SVG y down, plane y up)
    arc = lines["arc"][0]
    assert arc.start == pytest.approx([80 * MM, -50 * MM], abs=1e-6)
    assert arc.end == pytest.approx([90 * MM, -55 * MM], abs=1e-6)
    # the mid point of the arc lies on the transformed circle (x-80)^2/100 + (y+50-5... )
    mid = arc.point_at(0.5) / MM
    cx, cy = 80.0, -55.0   # centre of the circle (80, 55) in SVG -> y flipped
    assert ((mid[0] - cx) / 10) ** 2 + ((mid[1] - cy) / 5) ** 2 == pytest.approx(1.0, abs=1e-5)


def test_skewed_arc_is_the_affine_image_of_the_original():
    skew = '''<svg xmlns="http://www.w3.org/2000/svg" width="100" height="100">
      <g transform="translate(10,0) scale(2,1) rotate(20)"><path d="M0 0 A 10 5 30 0 1 20 10"/></g></svg>'''
    plain = skew.replace('transform="translate(10,0) scale(2,1) rotate(20)"', "")
    a = load_svg(skew, m_per_unit=1.0).lines[0]
    b = load_svg(plain, m_per_unit=1.0).lines[0]
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    # SVG -> plane flips y; apply the SVG transform in SVG coordinates
    T = np.array([[2, 0], [0, 1]]) @ np.array([[c, -s], [s, c]])
    for u in np.linspace(0, 1, 7):
        p = b.eval(u) * [1, -1]
        q = (T @ p + [10, 0]) * [1, -1]
        assert a.eval(u) == pytest.approx(q, abs=1e-9)


def test_bad_svg_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_svg(tmp_path / "missing.svg")
    with pytest.raises(ValueError, match="no drawable lines"):
        load_svg('<svg xmlns="http://www.w3.org/2000/svg"></svg>')


def test_phrases_are_two_left_aligned_lines_of_single_strokes():
    for phrase in PHRASES:
        dut = phrase_task(phrase, cap_height_m=0.05)
        assert dut.name == phrase
        starts = np.array([l.start for l in dut.lines])
        ys = np.concatenate([l.sample(0, 1, 1e-3)[:, 1] for l in dut.lines])
        # first word above y = -0.02, second below (baselines 0 and -0.08, cap 0.05)
        top = [l for l in dut.lines if l.sample(0, 1, 1e-3)[:, 1].min() > -0.03]
        bottom = [l for l in dut.lines if l.sample(0, 1, 1e-3)[:, 1].max() < -0.01]
        assert len(top) + len(bottom) == len(dut.lines)
        assert ys.max() == pytest.approx(0.05, abs=3e-3)
        xmin = lambda ls: min(l.sample(0, 1, 1e-3)[:, 0].min() for l in ls)
        assert 0 <= xmin(top) < 0.01 and 0 <= xmin(bottom) < 0.01
        assert all(l.kind in ("line", "polyline") for l in dut.lines)
        assert 1.0 < dut.total_length < 2.5
        assert np.isfinite(starts).all()


def test_text_rows_are_left_aligned():
    dut = text_task("Hx\nHyyyy", cap_height_m=0.05)
    rows = {}
    for l in dut.lines:
        rows.setdefault(l.source, []).append(l)
    xmin = {k: min(l.sample(0, 1, 1e-3)[:, 0].min() for l in v) for k, v in rows.items()}
    assert xmin["Hx"] == pytest.approx(xmin["Hyyyy"], abs=1e-12)
    ymax = {k: max(l.sample(0, 1, 1e-3)[:, 1].max() for l in v) for k, v in rows.items()}
    assert ymax["Hx"] - ymax["Hyyyy"] == pytest.approx(1.6 * 0.05)


def test_text_rejects_bad_input():
    with pytest.raises(ValueError, match="unknown Hershey font"):
        text_task("a", font="nope")
    with pytest.raises(ValueError, match="nothing to draw"):
        text_task("   ")


def test_line_parametrisation_by_length_from_both_ends():
    dut = Line("polyline", [[0, 0], [0.03, 0], [0.03, 0.01]])
    assert dut.length == pytest.approx(0.04)
    assert dut.point_at(0.5) == pytest.approx([0.02, 0])
    assert dut.point_at(0.875) == pytest.approx([0.03, 0.005])
    p = Progress()
    p.advance(True, 0.25)
    p.advance(False, 0.5)
    assert p.remaining == pytest.approx((0.25, 0.5))
    assert not p.completed
    p.advance(True, 0.9)          # overshoot is clipped at the other end's progress
    assert p.completed and p.s == pytest.approx(0.5)
    with pytest.raises(ValueError):
        p.advance(True, -0.1)


def test_curved_lines_are_uniform_in_length():
    dut = Line("cubic", [[0, 0], [0, 0.1], [0.1, 0.1], [0.1, 0]])
    pts = dut.point_at(np.linspace(0, 1, 11))
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert steps == pytest.approx(np.full(10, dut.length / 10), rel=1.5e-2)


def test_work_plane_maps_plane_to_world_and_back():
    dut = WorkPlane(origin=[1, 2, 0.5], ex=[0, 1, 0], ey=[0, 0, 1])
    assert dut.normal == pytest.approx([1, 0, 0])
    w = dut.to_world(np.array([[0.1, 0.2]]))
    assert w[0] == pytest.approx([1, 2.1, 0.7])
    p, h = dut.to_plane(w + dut.normal * 0.01)
    assert p[0] == pytest.approx([0.1, 0.2]) and h == pytest.approx([0.01])
    with pytest.raises(ValueError):
        WorkPlane(ex=[1, 0, 0], ey=[2, 0, 0])
