"""hhr.sim.ready.ReadyWait on LCM's in-process bus, with a test clock: whose report counts, the
timeout, names outside the rig (the same program end to end: tests/integration/test_sim_wait.py)."""
from __future__ import annotations

from hhr import msgs
from hhr.bus import Bus
from hhr.process import MEMQ_URL
from hhr.sim.ready import ReadyWait, parse_names


def status(process, reporter=None, rig="r"):
    m = msgs.process_status_t()
    m.rig, m.process, m.reporter = rig, process, reporter or process
    return m


class Clock:
    t = 100.0

    def __call__(self):
        return self.t


def make(names, timeout_s=10.0, rig_commands=None):
    bus, said, clock = Bus(MEMQ_URL), [], Clock()
    w = ReadyWait(bus, names, timeout_s, rig="r", rig_commands=rig_commands, say=said.append, clock=clock)
    return bus, w, said, clock


def test_parse_names():
    assert parse_names("logger,viewer") == ["logger", "viewer"]
    assert parse_names(" logger, viewer logger ") == ["logger", "viewer"]
    assert parse_names("") == [] and parse_names(None) == []


def test_only_a_process_own_report_on_this_rig_counts():
    bus, w, said, clock = make(["logger", "viewer"])
    for m in (status("viewer", reporter="runner"), status("viewer", rig="other"), status("logger")):
        bus.publish("RIG_STATUS", m)
    bus.drain(0)
    assert not w.poll() and w.waiting == ["viewer"] and w.message() == "waiting for viewer"
    clock.t += 6
    assert not w.poll() and "still waiting for viewer (6 s of 10 s)" in said[-1]
    bus.publish("RIG_STATUS", status("viewer", rig=""))   # a report naming no rig counts
    bus.drain(0)
    assert w.poll() and w.done and not w.timed_out and w.message() == ""
    assert w.waited_s == 6 and "logger, viewer reported after 6.0 s; starting" in said[-1]


def test_timeout_names_who_did_not_report():
    bus, w, said, clock = make(["logger", "viewer"])
    bus.publish("RIG_STATUS", status("logger"))
    bus.drain(0)
    clock.t += 10
    assert w.poll() and w.timed_out == ["viewer"]
    assert said[-1] == "TIMEOUT: no RIG_STATUS from viewer in 10 s; starting without it"
    assert w.message() == "started without viewer (no RIG_STATUS in 10 s)"


def test_names_outside_the_rig_are_not_waited_for():
    bus, w, said, clock = make(["logger", "viewer"], rig_commands="logger,sim")
    assert w.skipped == ["viewer"] and w.waiting == ["logger"]
    assert said[0].startswith("not waiting for viewer: not a command of this rig")
    bus2, w2, said2, _ = make(["viewer"], rig_commands="sim")
    assert w2.poll() and not w2.timed_out and w2.message() == ""


def failed(process, reporter=None, state=msgs.process_status_t.STATE_FAILED, message="", exit_code=0):
    m = status(process, reporter)
    m.state, m.message, m.exit_code = state, message, exit_code
    return m


def test_a_process_that_failed_or_exited_is_not_waited_for():
    # a viewer whose port is taken says so and exits; the runner reports a logger that exited:
    # neither will report as listening, so the world starts at once, and says without whom
    bus, w, said, clock = make(["logger", "viewer", "foxglove"])
    bus.publish("RIG_STATUS", failed("viewer", message="cannot listen on 127.0.0.1:8765: Address in use"))
    bus.publish("RIG_STATUS", failed("logger", reporter="runner", state=msgs.process_status_t.STATE_EXITED,
                                     exit_code=2))
    for state in (msgs.process_status_t.STATE_STARTING, msgs.process_status_t.STATE_STOPPED):
        bus.publish("RIG_STATUS", failed("foxglove", reporter="runner", state=state))   # neither says anything
    bus.drain(0)
    assert w.waiting == ["foxglove"] and not w.poll()
    assert "viewer failed: cannot listen on 127.0.0.1:8765: Address in use; not waiting for it" in said
    assert "logger exited (the runner says): exit code 2; not waiting for it" in said
    clock.t += 1.5
    bus.publish("RIG_STATUS", status("foxglove"))
    bus.drain(0)
    assert w.poll() and not w.timed_out
    assert w.failed == {"viewer": "cannot listen on 127.0.0.1:8765: Address in use", "logger": "exit code 2"}
    assert said[-1] == "foxglove reported after 1.5 s; starting without viewer, logger"
    assert w.message() == ("started without viewer (cannot listen on 127.0.0.1:8765: Address in use), "
                           "logger (exit code 2)")


def test_a_failure_on_another_rig_or_after_the_report_changes_nothing():
    bus, w, said, clock = make(["viewer"])
    other = failed("viewer")
    other.rig = "other"
    bus.publish("RIG_STATUS", other)
    bus.drain(0)
    assert w.waiting == ["viewer"]
    bus.publish("RIG_STATUS", status("viewer"))
    bus.publish("RIG_STATUS", failed("viewer"))   # after it reported: the wait is over already
    bus.drain(0)
    assert w.poll() and w.heard and not w.failed and w.message() == ""
