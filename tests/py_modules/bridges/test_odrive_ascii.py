"""ODrive ASCII protocol helpers and the simulated drive's watchdog."""
import math
import time

import pytest

from hhr.bridges import odrive_ascii as oa
from hhr.bridges.odrive_sim import CLOSED_LOOP, IDLE, Sim


def test_checksum_is_the_xor_of_the_bytes_before_the_star():
    assert oa.checksum("p 0 1.0 0 0") == 0x70 ^ 0x20 ^ 0x30 ^ 0x20 ^ 0x31 ^ 0x2E ^ 0x30 ^ 0x20 ^ 0x30 ^ 0x20 ^ 0x30
    ln = oa.line("f 0")
    assert ln == f"f 0*{oa.checksum('f 0')}\n".encode()
    assert oa.parse_reply(f"1.5 2.5*{oa.checksum('1.5 2.5')}\r\n") == "1.5 2.5"
    with pytest.raises(oa.OdriveError, match="mismatch"):
        oa.parse_reply("1.5 2.5*1")


def test_position_command_and_feedback_parsing_refuse_bad_numbers():
    assert oa.position_cmd(1, 0.25, -1.5) == "p 1 0.250000 -1.500000 0.0000"
    with pytest.raises(oa.OdriveError):
        oa.position_cmd(0, math.nan, 0)
    assert oa.parse_feedback("0.5 -0.25") == (0.5, -0.25)
    for bad in ("0.5", "a b", "inf 0"):
        with pytest.raises(oa.OdriveError):
            oa.parse_feedback(bad)


def test_joint_turns_round_trip():
    t = oa.joint_to_turns(0.3, 2.0, -1.0, 0.1)
    assert t == pytest.approx(-0.5)
    assert oa.turns_to_joint(t, 2.0, -1.0, 0.1) == pytest.approx(0.3)


def test_simulated_drive_follows_and_its_watchdog_drops_it_to_idle():
    dut = Sim(tau_s=0.01)
    dut.handle("w axis0.config.watchdog_timeout 0.05")
    dut.handle("w axis0.config.enable_watchdog 1")
    dut.handle(f"w axis0.requested_state {CLOSED_LOOP}")
    dut.handle("p 0 1.0 0 0")
    for _ in range(100):
        dut.step(0.001)
    assert float(dut.handle("f 0").split()[0]) == pytest.approx(1.0, abs=1e-3)
    time.sleep(0.06)  # no command for longer than the drive's watchdog timeout
    dut.step(0.001)
    assert dut.handle("r axis0.current_state") == str(IDLE)
    assert dut.handle("p 0 1.0 0 0*1") is None and dut.bad_lines == 1  # wrong checksum: ignored
