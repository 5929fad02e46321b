"""ODrive's ASCII serial protocol: command lines, optional XOR checksums, replies.

Commands used (firmware 0.5.6, Firmware/communication/ascii_protocol.cpp):
    p <axis> <pos turns> <vel_ff turns/s> <torque_ff Nm>   position setpoint with feed-forward (feeds the
                                                          watchdog); no reply
    f <axis>                                              feedback: replies "%f %f" (pos turns, vel turns/s)
    u <axis>                                              feed the axis watchdog; no reply
    sc                                                    clear every error; no reply
    r <property>  /  w <property> <value>                 read (the value, cut to 9 characters) / write
                                                          (no reply when it took) a property
A line may end in "*<checksum>", the decimal XOR of every byte before the '*';
the ODrive then answers with one as well ("...*NN\r\n"); a line with a wrong
checksum gets no answer at all. Refusals (REFUSALS) answer a command that
otherwise has no reply. Plain functions; no I/O.
"""
from __future__ import annotations

import math
import re


class OdriveError(ValueError):
    pass


# the firmware's refusals, in full; "invalid motor N" carries the number
REFUSALS = ("invalid command format", "invalid property", "not implemented", "unknown command")
_INVALID_MOTOR = re.compile(r"invalid motor \d+")


def refusal(body: str) -> str | None:
    """The refusal a reply is ("invalid motor" for "invalid motor N"), or None for an answer."""
    if body in REFUSALS:
        return body
    if _INVALID_MOTOR.fullmatch(body):
        return "invalid motor"
    return None


def checksum(body: str) -> int:
    c = 0
    for b in body.encode("ascii"):
        c ^= b
    return c


def line(body: str, with_checksum: bool = True) -> bytes:
    """One command line, newline-terminated, with its checksum unless asked not to."""
    if "\n" in body or "*" in body:
        raise OdriveError(f"bad command {body!r}")
    return (f"{body}*{checksum(body)}\n" if with_checksum else f"{body}\n").encode("ascii")


def split_checksum(text: str) -> tuple[str, int | None]:
    """'body*123' -> ('body', 123); no '*' -> (text, None); a malformed checksum raises."""
    if "*" not in text:
        return text, None
    body, _, cs = text.rpartition("*")
    try:
        return body, int(cs)
    except ValueError:
        raise OdriveError(f"malformed checksum in {text!r}") from None


def parse_reply(raw: str) -> str:
    """A reply line with its checksum checked (if it has one)."""
    body, cs = split_checksum(raw.strip())
    if cs is not None and cs != checksum(body):
        raise OdriveError(f"checksum mismatch in {raw!r}")
    return body


def position_cmd(axis: int, pos_turns: float, vel_ff: float, torque_ff: float = 0.0) -> str:
    for v, what in ((pos_turns, "position"), (vel_ff, "velocity"), (torque_ff, "torque")):
        if not math.isfinite(v):
            raise OdriveError(f"{what} {v!r} is not finite")
    return f"p {axis} {pos_turns:.6f} {vel_ff:.6f} {torque_ff:.4f}"


def parse_feedback(body: str) -> tuple[float, float]:
    parts = body.split()
    if len(parts) != 2:
        raise OdriveError(f"feedback {body!r}: expected '<pos> <vel>'")
    try:
        pos, vel = float(parts[0]), float(parts[1])
    except ValueError:
        raise OdriveError(f"feedback {body!r}: not numbers") from None
    if not (math.isfinite(pos) and math.isfinite(vel)):
        raise OdriveError(f"feedback {body!r}: not finite")
    return pos, vel


def joint_to_turns(angle_rad: float, turns_per_rad: float, sign: float, offset_turns: float) -> float:
    return sign * angle_rad * turns_per_rad + offset_turns


def turns_to_joint(turns: float, turns_per_rad: float, sign: float, offset_turns: float) -> float:
    return (turns - offset_turns) / (sign * turns_per_rad)
