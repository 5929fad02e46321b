"""The manual-mode spray person: when they press the trigger along a raster."""
from types import SimpleNamespace

import numpy as np
import pytest

from hhr.studies import spray_person as sp

V = 0.15
# a row at z = 1.00 from y = +0.14 to -0.14 (1.0 .. 2.867 s), up 2 cm, back along
# z = 1.02, down again and a second pass along z = 1.00
WPS = [[0.0, 0.2, 0.14, 1.00], [1.0, 0.2, 0.14, 1.00], [1.0 + 0.28 / V, 0.2, -0.14, 1.00],
       [1.0 + 0.28 / V + 0.02 / V, 0.2, -0.14, 1.02], [1.0 + 0.56 / V + 0.02 / V, 0.2, 0.14, 1.02],
       [1.0 + 0.56 / V + 0.04 / V, 0.2, 0.14, 1.00], [1.0 + 0.84 / V + 0.04 / V, 0.2, -0.14, 1.00]]


def strip_target():
    """Cells needing paint along z = 1.00 for |y| <= 0.05, 2 mm apart, facing -x."""
    y = np.arange(-0.05, 0.05 + 1e-9, 0.002)
    c = np.column_stack([np.full_like(y, 0.4), y, np.full_like(y, 1.0)])
    return SimpleNamespace(centroids=c, normals=np.tile([-1.0, 0, 0], (len(y), 1)), required=np.ones(len(y)))


def test_rows_and_pass_counts():
    t, y, z, row = sp.aim_track(WPS, 100.0)
    counts = sp.pass_counts(WPS, row)
    at = lambda s: int(np.searchsorted(t, s))   # noqa: E731
    assert row[at(0.5)] == -1                                  # holding at the start: not a row
    assert counts[at(1.5)] == 0 and z[at(1.5)] == pytest.approx(1.0)
    assert row[at(2.95)] == -1                                 # the row change
    assert counts[at(4.0)] == 0 and z[at(4.0)] == pytest.approx(1.02)
    assert counts[at(6.5)] == 1 and z[at(6.5)] == pytest.approx(1.0)   # second pass at z = 1.00


def test_presses_cover_the_strip_late_by_the_delay():
    # aim enters |y| <= 0.05 + radius at y = 0.055: t = 1 + 0.085/0.15; leaves at y = -0.055
    trig = sp.manual_trigger(WPS, strip_target(), 100.0, np.random.default_rng(0), passes=1,
                             delay_s=0.1, sd_s=0.0, radius_m=0.005)
    assert len(trig) == 1                       # one pass only: the second row at 1.00 is not sprayed
    on, off = trig[0]
    assert on == pytest.approx(1 + 0.085 / V + 0.1, abs=2 * sp.DT_S)
    assert off == pytest.approx(1 + 0.195 / V + 0.1, abs=2 * sp.DT_S)


def test_passes_and_duration_limit_the_presses():
    two = sp.manual_trigger(WPS, strip_target(), 100.0, np.random.default_rng(0), passes=2, sd_s=0.0)
    assert len(two) == 2 and two[1][0] > 1.0 + 0.56 / V    # the second press is on the third row
    short = sp.manual_trigger(WPS, strip_target(), 2.0, np.random.default_rng(0), passes=2, sd_s=0.0)
    assert len(short) == 1 and short[0][1] <= 2.0 + 0.12 + sp.DT_S   # the trial ends mid-strip


def test_timing_spread_scales_with_skill():
    def spread(skill):
        ons = [sp.manual_trigger(WPS, strip_target(), 100.0, np.random.default_rng(s), passes=1,
                                 delay_s=0.1, sd_s=0.08, skill=skill)[0][0] for s in range(200)]
        return float(np.std(ons))
    assert spread(0.5) == pytest.approx(0.04, rel=0.25)
    assert spread(1.0) == pytest.approx(0.08, rel=0.25)
