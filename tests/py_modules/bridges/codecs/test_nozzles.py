"""The inkjet nozzle row as a one-axis gantry."""
import pytest

from hhr.bridges.codecs import nozzles as nz


def test_row_geometry_is_the_xaar_128():
    assert nz.nozzle_pos_m(0) == pytest.approx(-8.7e-3)
    assert nz.nozzle_pos_m(127) == pytest.approx(8.7e-3)
    assert nz.PITCH_M == pytest.approx(137e-6, abs=0.5e-6)


def test_nozzles_at_picks_those_within_half_the_width():
    assert nz.nozzles_at(nz.nozzle_pos_m(40), 0.0) == [40]
    got = nz.nozzles_at(nz.nozzle_pos_m(40), 0.5e-3)
    assert got == [39, 40, 41]  # 0.25 mm each side: 1.8 pitches
    assert nz.nozzles_at(0.02, 0.5e-3) == []  # off the row
    assert nz.nozzles_at(-8.7e-3, 0.5e-3) == [0, 1]


def test_mask_events_gate_the_position_by_the_valve():
    on, off = 1000, 2000
    ev = nz.mask_events(0, [(on, True), (off, False)], False, prev_pos_m=nz.nozzle_pos_m(10),
                        pos_m=nz.nozzle_pos_m(100), arrive_us=1500, width_m=0.0)
    assert ev == [(0, []), (1000, [10]), (1500, [100]), (2000, [])]


def test_valve_state_before_the_first_event_carries_over():
    assert nz.valve_state_at([(10, False)], 5, True) is True
    assert nz.valve_state_at([(10, False)], 10, True) is False
