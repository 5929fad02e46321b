"""The sparse heatmap (ch. 8.3.2): octree radius query + stepping along lines equals
stepping along every line, and follows progress."""
import numpy as np
import pytest

from hhr.drawing.store import LineStore
from hhr.drawing.task import phrase_task


def brute_heatmap(store, xe, ye):
    out = np.zeros((len(ye) - 1, len(xe) - 1))
    for i, (mid, seg, fm) in enumerate(store._steps):
        if store.progress[i].completed or i in store.taken:
            continue
        a, b = store.progress[i].remaining
        keep = (fm >= a) & (fm <= b)
        h, _, _ = np.histogram2d(mid[keep, 1], mid[keep, 0], bins=[ye, xe], weights=seg[keep])
        out += h
    return out


def test_heatmap_equals_stepping_along_every_line_and_follows_progress():
    store = LineStore(phrase_task("Argemone Mexicana"))
    dut, xe, ye = store.heatmap(0.08)
    assert dut == pytest.approx(brute_heatmap(store, xe, ye), abs=1e-12)
    # 1 mm steps cut polyline corners by well under 1 % of the length
    assert dut.sum() == pytest.approx(store.task.total_length, rel=5e-3)
    # draw half of line 0 and all of line 1: the map loses exactly that length
    store.progress[0].advance(True, 0.5)
    store.progress[1].advance(False, 1.0)
    after, _, _ = store.heatmap(0.08, lo=(xe[0], ye[0]), hi=(xe[-1], ye[-1]))
    assert after == pytest.approx(brute_heatmap(store, xe, ye), abs=1e-12)
    lost = dut.sum() - after.sum()
    assert lost == pytest.approx(0.5 * store.lengths[0] + store.lengths[1], rel=2e-2)
    # finer pixels than a line is long still find every line (the search radius covers it)
    fine, xf, yf = store.heatmap(0.01)
    assert fine == pytest.approx(brute_heatmap(store, xf, yf), abs=1e-12)
