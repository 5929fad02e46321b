"""The simulated ODrive (hhr.bridges.sims.odrive_sim, hhr-odrive-sim) against firmware 0.5.6, point by point."""
import pytest

from hhr.bridges.codecs import odrive_ascii as oa
from hhr.bridges.sims.odrive_sim import OdriveSim


# ------------------------------------------------------------------ the simulated ODrive against firmware 0.5.6
# Each test is one point of ascii_protocol.cpp / axis.cpp / odrive-interface.yaml at fw-v0.5.6.

class Drive:
    """An OdriveSim driven with explicit time: lines in, the bytes it sends out."""

    def __init__(self, **kw):
        self.sim = OdriveSim(**{"baud": 0, **kw})
        self.t = 100.0

    def run(self, s: float, dt: float = 0.001):
        for _ in range(int(round(s / dt))):
            self.t += dt
            self.sim.step(self.t)

    def send(self, *lines, end=b"\n") -> bytes:
        for ln in lines:
            self.sim.receive(ln.encode() + end, self.t)
        self.sim.step(self.t)
        self.t += 1.0   # let everything out (at the configured baud)
        out = self.sim.take_output(self.t)
        self.t -= 1.0
        return out

    def axis(self, k=0):
        return self.sim.axes[k]


def test_replies_end_in_crlf_and_carry_a_checksum_only_when_asked():
    d = Drive()
    assert d.send("f 0") == b"0.000000 0.000000\r\n"      # "%f %f"
    body = "0.000000 0.000000"
    assert d.send(f"f 0*{oa.checksum('f 0')}") == f"{body}*{oa.checksum(body)}\r\n".encode()
    assert oa.parse_reply(d.send(f"f 0*{oa.checksum('f 0')}").decode()) == body


def test_a_bad_checksum_gets_no_reply_and_has_no_effect():
    d = Drive()
    assert d.send("p 0 1.5 0 0*1") == b"" and d.send("f 0*1") == b""
    assert d.axis().input_pos == 0.0 and d.sim.counters["bad_checksum"] == 2


def test_which_commands_reply():
    d = Drive()
    for c in ("p 0 1 0 0", "q 0 1 2 3", "v 0 1 0", "c 0 0.1", "t 0 1", "u 0", "w axis0.config.watchdog_timeout 0.5",
              "ss", "se", "sr", "sc"):
        assert d.send(c) == b"", c
    assert d.send("f 1").count(b"\r\n") == 1
    assert d.send("r axis0.config.watchdog_timeout") == b"0.500000\r\n"
    assert d.send("i").count(b"\r\n") == 3


def test_refusals():
    d = Drive()
    assert d.send("p 2 1.0") == b"invalid motor 2\r\n"
    assert d.send("f 7") == b"invalid motor 7\r\n"
    assert d.send("p 0") == b"invalid command format\r\n"
    assert d.send("r axis0.nothing") == b"invalid property\r\n"
    assert d.send("w axis0.nothing 1") == b"invalid property\r\n"
    assert d.send("w axis0.current_state 8") == b"not implemented\r\n"      # read-only
    assert d.send("w axis0.config.enable_watchdog True") == b"not implemented\r\n"   # booleans are integers
    assert d.send("x") == b"unknown command\r\n"


def test_booleans_and_enums_read_as_integers_and_reads_are_cut_to_9_characters():
    d = Drive()
    d.send("w axis0.config.enable_watchdog 1")
    assert d.send("r axis0.config.enable_watchdog") == b"1\r\n"
    assert d.send("r axis0.current_state") == b"1\r\n"
    d.send("w axis0.controller.input_pos 1234.5678")
    assert d.send("r axis0.controller.input_pos") == b"1234.5678\r\n"        # "1234.567800" cut to 9


def test_the_watchdog_is_checked_in_every_state_and_enabling_it_does_not_feed_it():
    d = Drive()
    d.send("w axis0.config.watchdog_timeout 0.2", "w axis0.config.enable_watchdog 1")
    d.run(0.002)
    assert d.axis().error & 0x800, "enabled without a feed: trips at once, in idle"
    d = Drive()
    d.send("w axis0.config.watchdog_timeout 0.2", "u 0", "w axis0.config.enable_watchdog 1")
    d.run(0.1)
    assert d.axis().error == 0
    d.run(0.15)
    assert d.axis().error == 0x800 and d.axis().state == 1   # idle the whole time, tripped all the same


def test_a_latched_watchdog_error_disarms_every_cycle_until_sc_clears_it():
    d = Drive()
    d.send("w axis0.config.watchdog_timeout 0.2", "u 0", "w axis0.config.enable_watchdog 1",
           "w axis0.requested_state 8")
    assert d.axis().state == 8
    d.run(0.3)                                       # no commands: tripped, idle
    assert d.axis().state == 1 and d.axis().error == 0x800
    d.send("w axis0.requested_state 8", "p 0 0.5 0 0")   # requested_state clears only INVALID_STATE
    d.run(0.01)
    assert d.axis().state == 1 and d.axis().error == 0x800
    d.send("u 0", "sc", "w axis0.requested_state 8")
    for _ in range(10):
        d.send("p 0 0.5 0 0")
        d.run(0.01)
    assert d.axis().state == 8 and d.axis().error == 0
    assert d.axis().pos == pytest.approx(0.5, abs=0.01)
    d.send("w axis0.requested_state 5")              # not a state: INVALID_STATE, cleared by the next request
    assert d.axis().error & 0x1
    d.send("w axis0.requested_state 1")
    assert not d.axis().error & 0x1


def test_passthrough_position_is_not_offset_by_the_velocity_feed_forward():
    d = Drive(tau_s=0.01)
    d.send("w axis0.config.watchdog_timeout 5", "u 0", "w axis0.config.enable_watchdog 1", "w axis0.requested_state 8")
    d.send("p 0 1.0 2.0 0")
    d.run(0.5)
    # the setpoint stays 1.0: the axis settles 2.0 turns/s x tau ahead of it, not drifting away
    assert d.axis().input_pos == 1.0
    assert d.axis().pos == pytest.approx(1.0 + 2.0 * 0.01, abs=1e-3)


def test_a_reply_made_while_the_previous_one_is_still_going_out_is_dropped():
    d = Drive(baud=115200)
    out = d.send("f 0", "f 1")                        # back to back: the second answer is lost
    assert out.count(b"\r\n") == 1 and d.sim.counters["replies_dropped_busy"] == 1
    d.run(0.01)
    assert d.send("f 1").count(b"\r\n") == 1           # once the first has gone out, fine again


def test_lines_end_at_cr_lf_or_bang_and_comments_are_cut():
    d = Drive()
    assert d.send("f 0", end=b"!") == b"0.000000 0.000000\r\n"
    assert d.send("u 0 ; feed it") == b""
    assert d.send("f 0", end=b"\r\n") == b"0.000000 0.000000\r\nunknown command\r\n"   # and an empty line
