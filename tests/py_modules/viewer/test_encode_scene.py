"""Frames, scene files and the reference heatmap, without a bus or browser."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hhr import msgs
from hhr.viewer import encode, feed, scene as hscene


def whole_state(utime, mesh, paint, required, coverage=0.0):
    """A whole paint state as the bridge hands it to the encoder (hhr.paint_wire.PaintMirror.view() shape)."""
    m = msgs.paint_state_t()
    m.utime, m.mesh, m.n_cells = int(utime), mesh, len(paint)
    m.paint = np.asarray(paint, np.float32).tolist()
    m.required = np.asarray(required, np.float32).tolist()
    m.coverage = m.score = coverage
    return m


def test_paint_frame_round_trip_uint8_when_required_is_binary():
    req = np.array([0, 1, 1, 0, 1], np.float32)
    paint = np.array([0.0, 0.5, 1.25, 2.0, np.nan], np.float32)
    dut = encode.paint_state("PAINT_STATE", 42, whole_state(123456789, "mannequin", paint, req, coverage=0.4))
    got = encode.decode_paint_frame(dut)
    assert got["id"] == 42 and got["u"] == 123456789 and got["mesh"] == "mannequin"
    np.testing.assert_array_equal(got["paint"], paint)
    np.testing.assert_array_equal(got["required"], req)
    assert got["coverage"] == pytest.approx(0.4)
    # header + "mannequin" padded to 12 + 5 float32 + 5 uint8
    assert len(dut) == encode.PAINT_HEADER.size + 12 + 20 + 5
    assert (encode.PAINT_HEADER.size + 12) % 4 == 0


def test_paint_frame_float_required_kept_exactly():
    req = np.array([0.5, 1.0, 0.25], np.float32)
    dut = encode.paint_state("PAINT_STATE", 1, whole_state(1, "m", [0.1, 0.2, 0.3], req))
    got = encode.decode_paint_frame(dut)
    np.testing.assert_array_equal(got["required"], req)
    assert len(dut) == encode.PAINT_HEADER.size + 4 + 12 + 12


def test_paint_frame_rejects_count_mismatch():
    m = whole_state(1, "m", [0.1, 0.2], [1, 1])
    m.n_cells = 3
    with pytest.raises(ValueError, match="n_cells=3"):
        encode.paint_state("PAINT_STATE", 1, m)


def test_json_frames_are_compact_and_nan_safe():
    s = feed.state(7, [1.0, float("nan"), 3.0])
    d = json.loads(encode.state("STATE_ROBOT", 9, s))
    assert d["t"] == "state" and d["id"] == 9 and d["u"] == 7 and d["p"] == [1.0, None, 3.0]
    line = json.loads(encode.line_progress("LINE_PROGRESS", 1, feed.line(5, 3, 0.25, 0.75, 9, 2)))
    assert (line["l"], line["sc"], line["ec"], line["done"], line["n"], line["nd"]) == (3, 0.25, 0.75, True, 9, 2)
    m = msgs.process_status_t()
    m.process, m.n_counters, m.counter_name, m.counter_value = "eskf", 2, ["imu_in", "bad"], [10, 0]
    st = json.loads(encode.status("RIG_STATUS", 2, m))
    assert st["proc"] == "eskf" and st["counters"] == {"imu_in": 10, "bad": 0}


def test_latest_key_keeps_one_per_line_and_process():
    a, b = feed.line(1, 3, 0, 0, 5, 0), feed.line(1, 4, 0, 0, 5, 0)
    assert encode.latest_key("line", "LINE_PROGRESS", a) != encode.latest_key("line", "LINE_PROGRESS", b)
    assert encode.latest_key("state", "STATE_ROBOT", None) == ("STATE_ROBOT",)


def test_example_scene_is_valid_and_sized():
    sc = hscene.example_scene(n_faces=20000)
    hscene.validate(sc)
    assert abs(len(sc["meshes"][0]["faces"]) - 20000) < 600
    assert [l["id"] for l in sc["lines"]] == list(range(6))


@pytest.mark.parametrize("edit, where", [
    (lambda s: s.update(version=2), "version"),
    (lambda s: s["lines"].append({"id": 0, "points": [[0, 0, 0], [1, 0, 0]]}), "appears twice"),
    (lambda s: s["meshes"][0]["faces"].append([0, 1, 10 ** 6]), "meshes[0].faces"),
    (lambda s: s["work_plane"].update(x_axis=[1, 1, 0]), "work_plane"),
    (lambda s: s["trials"]["sweep-0"].update(view="fancy"), "view"),
    (lambda s: s.update(colour="red"), "unknown key"),
    (lambda s: s["robot"].update(reach_radius_m=-1), "reach_radius_m"),
])
def test_scene_errors_name_the_key(edit, where):
    sc = hscene.example_scene(n_faces=50)
    edit(sc)
    with pytest.raises(hscene.SceneError, match=where.replace("[", r"\[").replace("]", r"\]")):
        hscene.validate(sc)


def _one_line_scene(points, cell=0.1, nx=4, ny=2):
    return {"version": 1, "lines": [{"id": 0, "points": points}],
            "work_plane": {"origin": [0, 0, 0], "x_axis": [1, 0, 0], "y_axis": [0, 1, 0]},
            "heatmap": {"origin": [0, 0, 0], "cell_m": cell, "nx": nx, "ny": ny}}


def test_heatmap_density_is_length_inside_each_pixel():
    sc = _one_line_scene([[0.05, 0.05, 0], [0.35, 0.05, 0]])   # 0.3 m: half a pixel, two, half
    d = hscene.heatmap_density(sc)
    np.testing.assert_allclose(d[:, 0], [0.05, 0.1, 0.1, 0.05], atol=1e-3)
    assert d[:, 1].sum() == 0
    # drawn from the start to 50 %: the first 0.15 m are gone
    d = hscene.heatmap_density(sc, {0: (0.5, 0.0, False)})
    np.testing.assert_allclose(d[:, 0], [0, 0, 0.1, 0.05], atol=1e-3)
    assert hscene.heatmap_density(sc, {0: (0.2, 0.0, True)}).sum() == 0
    # a diagonal: total length is kept
    sc = _one_line_scene([[0.01, 0.01, 0], [0.39, 0.19, 0]])
    assert hscene.heatmap_density(sc).sum() == pytest.approx(math.hypot(0.38, 0.18), rel=1e-6)
