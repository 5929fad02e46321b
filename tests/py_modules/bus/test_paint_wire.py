"""PAINT_STATE as small updates (hhr.paint_wire): a mirror that gets every
update, or loses some, ends with the publisher's paint; losses are counted;
an update of a spraying rig is a few kB, not the 134 kB of paint_state_t."""
from __future__ import annotations

import numpy as np
import pytest

from hhr import msgs
from hhr.paint_wire import QUANTUM, PaintEncoder, PaintMirror, full_update

N = 16_750   # the plate's cells (134 kB / 8 bytes of paint_state_t)


def spray_run(n_updates, rng, spot=300):
    """Paint as a nozzle sweeping a strip leaves it: a moving spot of cells grows each update."""
    paint = np.zeros(N)
    required = (np.arange(N) % 7 != 0).astype(float)
    for k in range(n_updates):
        c = (k * 97) % (N - spot)
        paint[c:c + spot] += rng.uniform(0.0, 0.05, spot)
        yield paint.copy(), required


def encoder(required, **kw):
    return PaintEncoder("plate", required, lambda p: {"coverage": float(np.mean(p > 0.5)), "mse": 0.0,
                                                       "overspray": 0.0, "score": 0.0}, **kw)


def test_every_update_received_gives_the_publishers_paint_and_fits_a_few_datagrams():
    rng = np.random.default_rng(1)
    enc = mir = None
    sizes = []
    for paint, req in spray_run(60, rng):
        if enc is None:
            enc, mir = encoder(req), PaintMirror()
        m = enc.update(paint, 1000)
        data = m.encode()
        sizes.append(len(data))
        assert mir.apply(msgs.paint_update_t.decode(data))
        assert mir.paint_complete
        np.testing.assert_array_equal(mir.paint, enc.published())
        assert np.max(np.abs(mir.paint - paint)) <= QUANTUM / 2 + 1e-12
    # after one refresh cycle (20 updates) the required density is known too
    assert mir.complete and mir.missed == 0
    np.testing.assert_array_equal(mir.required, req)
    old = msgs.paint_state_t()
    old.n_cells, old.paint, old.required = N, [0.0] * N, [0.0] * N
    assert max(sizes) < 10_000 < 130_000 < len(old.encode())


def test_lost_updates_are_counted_recovered_within_resend_and_refreshed_after():
    rng = np.random.default_rng(2)
    runs = list(spray_run(80, rng))
    enc, mir = encoder(runs[0][1], resend=3, refresh_updates=20), PaintMirror()
    for k, (paint, _) in enumerate(runs):
        m = enc.update(paint, k)
        if k in (5, 6):              # two in a row: the third repeats their cells
            continue
        if 30 <= k < 40:             # ten in a row: only the refresh heals this
            continue
        mir.apply(m)
        if k == 7:
            assert mir.paint_complete and mir.recovered == 2
            np.testing.assert_array_equal(mir.paint, enc.published())
        if k == 40:
            assert not mir.paint_complete
            assert not np.array_equal(mir.paint, enc.published())
    assert mir.missed == 12 and mir.recovered == 2
    assert mir.paint_complete            # 40 updates since the loss: two refresh cycles
    np.testing.assert_array_equal(mir.paint, enc.published())
    assert mir.counters("paint")["paint_missed"] == 12


def test_a_late_consumer_counts_what_it_missed_and_completes_after_a_cycle():
    runs = list(spray_run(50, np.random.default_rng(3)))
    enc, mir = encoder(runs[0][1]), PaintMirror()
    for k, (paint, _) in enumerate(runs):
        m = enc.update(paint, k)
        if k >= 10:
            mir.apply(m)
    assert mir.missed == 10 and mir.complete
    np.testing.assert_array_equal(mir.paint, enc.published())


def test_publisher_restart_resets_the_mirror():
    req = np.ones(10)
    mir = PaintMirror()
    mir.apply(full_update(1, "m", np.full(10, 0.5), req, seq=4))
    mir.apply(full_update(2, "m", np.zeros(10), req, seq=0))
    assert mir.restarts == 1 and mir.missed == 4
    np.testing.assert_array_equal(mir.paint, np.zeros(10))


@pytest.mark.parametrize("edit, what", [
    (lambda m: setattr(m, "n_changed", m.n_changed + 1), "n_changed"),
    (lambda m: setattr(m, "refresh_first", 99), "refresh slice"),
    (lambda m: (setattr(m, "changed_cell", [12]), setattr(m, "changed_paint", [1]),
                setattr(m, "n_changed", 1)), "changed cell outside"),
    (lambda m: setattr(m, "quantum", 0.0), "quantum"),
])
def test_malformed_updates_are_refused_and_counted(edit, what):
    m = full_update(1, "m", np.zeros(10), np.ones(10))
    edit(m)
    mir = PaintMirror()
    assert not mir.apply(m)
    assert mir.bad == 1 and what in mir.last_error and mir.received == 0


def test_saturation_is_counted_not_wrapped():
    enc = encoder(np.ones(4))
    m = enc.update(np.array([0.0, 1.0, 9.0, 100.0]), 1)
    assert enc.saturated == 2 and max(m.changed_paint) == 32767 and min(m.changed_paint) >= 0


def test_a_repeated_update_is_a_duplicate_not_a_restart():
    req = np.ones(10)
    mir = PaintMirror()
    m = full_update(1, "m", np.full(10, 0.5), req, seq=3)
    mir.apply(m)
    mir.apply(m)
    assert mir.duplicates == 1 and mir.restarts == 0 and mir.missed == 3
    np.testing.assert_array_equal(mir.paint, np.full(10, 0.5))
