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


def make(names, timeout_s=10.0, rig_commands=None, own_command=""):
    bus, said, clock = Bus(MEMQ_URL), [], Clock()
    w = ReadyWait(bus, names, timeout_s, rig="r", rig_commands=rig_commands, say=said.append, clock=clock,
                  own_command=own_command)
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


def orders(sheriff, deputy, **cmds):
    """procman's orders_t from ``sheriff`` to ``deputy``: command id -> (desired_runid, force_quit)."""
    from hhr import pm
    from procman_lcm import cmd_desired_t, cmd_t
    m = pm.orders_t()
    m.utime, m.deputy_id, m.sheriff_id = 1, deputy, sheriff
    for cid, (runid, force_quit) in cmds.items():
        c = cmd_desired_t()
        c.cmd = cmd_t()
        c.cmd.command_id, c.cmd.exec_str, c.cmd.group = cid, f"hhr-{cid}", ""
        c.desired_runid, c.force_quit = runid, force_quit
        m.cmds.append(c)
    m.ncmds = len(m.cmds)
    return m


def test_under_the_real_procman_a_command_the_sheriff_does_not_run_is_not_waited_for():
    # the rig started without its view group: the sheriff orders the viewer's deputy (another
    # host) not to run it. Only the orders of the sheriff that also orders our own command count.
    bus, w, said, clock = make(["logger", "viewer", "foxglove"], own_command="sim")
    bus.publish("PM_ORDERS", orders("desk-sheriff", "desk", viewer=(0, False), foxglove=(3, False)))
    bus.publish("PM_ORDERS", orders("another", "robot", logger=(0, True)))   # orders no "sim": not ours
    bus.drain(0)
    assert w.waiting == ["logger", "viewer", "foxglove"], "orders of a sheriff that does not run us counted"
    bus.publish("PM_ORDERS", orders("desk-sheriff", "robot", sim=(1, False), logger=(1, False)))
    bus.drain(0)
    # now desk-sheriff is ours: its earlier orders to desk count (viewer never started); foxglove
    # and the logger are ordered to run and are still waited for
    assert w.waiting == ["logger", "foxglove"] and w.not_run == ["viewer"]
    assert "not waiting for viewer: procman's sheriff does not run it (not started, PM_ORDERS)" in said
    bus.publish("PM_ORDERS", orders("desk-sheriff", "desk", viewer=(0, False), foxglove=(3, True)))   # stopped
    bus.publish("RIG_STATUS", status("logger"))
    bus.drain(0)
    assert w.poll() and not w.timed_out and w.not_run == ["viewer", "foxglove"]
    assert said[-1] == "logger reported after 0.0 s; starting without viewer, foxglove"
    assert w.message() == "started without viewer (procman does not run it), foxglove (procman does not run it)"


def test_under_hhr_rig_run_the_orders_are_not_read():
    bus, w, said, clock = make(["viewer"], rig_commands="sim,viewer", own_command="sim")
    bus.publish("PM_ORDERS", orders("s", "d", sim=(1, False), viewer=(0, False)))
    bus.drain(0)
    assert w.waiting == ["viewer"] and not w.not_run
