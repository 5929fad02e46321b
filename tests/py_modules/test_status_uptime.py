"""RIG_STATUS uptime_s means the same in Python as in C++ (hhr::StatusReporter):
the process's own time (bus time) since its first report, not wall time."""
from __future__ import annotations

import time

import pytest

from hhr.bus import Bus, StatusReporter
from hhr.msgs import process_status_t


def test_uptime_is_bus_time_since_the_first_report(lcm_url):
    bus = Bus(lcm_url)
    got: list[float] = []
    bus.subscribe("RIG_STATUS", process_status_t, lambda m: got.append(m.uptime_s))
    status = StatusReporter(bus, "test")
    time.sleep(0.05)                       # wall time passes before the first report: not counted
    status.publish(5_000_000)              # a direct report first
    assert status.maybe_publish(5_500_000)
    assert not status.maybe_publish(6_000_000)
    assert status.maybe_publish(7_500_000)
    deadline = time.monotonic() + 20
    while len(got) < 3 and time.monotonic() < deadline:
        bus.handle(0.1)
    assert got == pytest.approx([0.0, 0.5, 2.5], abs=1e-9)
