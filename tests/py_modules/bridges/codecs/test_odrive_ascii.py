"""ODrive's ASCII protocol helpers (hhr.bridges.codecs.odrive_ascii): checksums, setpoint and feedback lines,
refusals, against firmware 0.5.6's ascii_protocol.cpp."""
import math

import pytest

from hhr.bridges.codecs import odrive_ascii as oa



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


def test_refusals_are_the_firmware_strings():
    for body, kind in (("invalid command format", "invalid command format"), ("invalid motor 2", "invalid motor"),
                       ("invalid property", "invalid property"), ("not implemented", "not implemented"),
                       ("unknown command", "unknown command")):
        assert oa.refusal(body) == kind
    assert oa.refusal("0.500000 0.000000") is None and oa.refusal("invalid motor") is None
