"""hhr-odrive-sim: a simulated ODrive v3.6 (two axes) with firmware 0.5.6's ASCII protocol, on a pseudo-terminal.

Imitates ODrive firmware 0.5.6 (read from its source: Firmware/communication/ascii_protocol.cpp,
Firmware/MotorControl/axis.cpp, Firmware/odrive-interface.yaml), point by point:

* Lines end at '\\r', '\\n' or '!'; ';' starts a comment; a line over 255 B is discarded up to the next end.
* "*NN" (decimal XOR of the bytes before '*'): a wrong or unreadable checksum -> no reply and no effect;
  replies to a checksummed line end in "*NN\\r\\n", others in "\\r\\n". Replies are cut to 63 B.
* p/q/v/c/t <motor> ...: setpoints, no reply; feed that axis' watchdog. u <motor>: feeds, no reply.
  f <motor>: replies "%f %f" (encoder pos_estimate, vel_estimate). ss, se, sr: no reply (no effect here);
  sc: clears every error, no reply. r <property>: its value cut to 9 characters (the firmware's 10-byte
  buffer), booleans and enums as integers; w <property> <value>: no reply when it took.
  Refusals: "invalid command format" (too few fields), "invalid motor N" (N >= 2), "invalid property"
  (no such property, also to an r), "not implemented" (a value that does not parse, a read-only
  property), "unknown command" (anything else, the empty line included). h and i answer several lines.
* Watchdog: checked every control cycle in any state while config.enable_watchdog is 1: a counter
  reset to config.watchdog_timeout by each feed counts down; at 0 the axis error gets
  WATCHDOG_TIMER_EXPIRED (0x800). Enabling the watchdog does not feed it (the counter starts at 0, so
  enabling without a feed trips at once). Entering closed loop feeds it (axis.cpp).
* An axis error stays latched and disarms the axis every cycle (closed loop -> idle) until it is cleared
  (sc, or writing axisN.error). Writing requested_state clears only INVALID_STATE (0x1): with another
  error latched the axis enters closed loop and drops back to idle in the next cycle.
* Entering closed loop sets input_pos to the current position. Passthrough input mode: the position
  setpoint is input_pos (vel_ff is not integrated into it); the axis follows it with a first-order lag
  of --tau-s plus the velocity feed-forward.
* A reply produced while the previous one is still being sent (at --baud, 10 bits a byte) is dropped;
  the bytes reach the pty when the UART would have sent them. --drop-replies P drops a fraction P of
  the replies as well (line noise; the bench's case).

Not imitated: calibration (the motors are pre-calibrated), other control and input modes' dynamics,
the CAN and native protocols. ``--link PATH`` becomes a symlink to the pty; ``--report`` prints the
final state as one JSON line on exit.

API for other programs (stable): ``OdriveSim(tau_s, baud, drop_replies, seed)``; ``receive(bytes, now)``,
``step(now)``, ``take_output(now) -> bytes``; ``axes[k].pos / .vel / .input_pos / .state / .error``;
``counters``; ``serve_pty(sim, link, stopped)`` runs it on a pty.
"""
from __future__ import annotations

import json
import os
import random
import re
import select
import sys
import termios
import time
import tty

FIRMWARE = (0, 5, 6)
HW = (3, 6, 24)
IDLE, CLOSED_LOOP = 1, 8
UNDEFINED = 0
ERROR_INVALID_STATE, ERROR_WATCHDOG_TIMER_EXPIRED = 0x1, 0x800
CONTROL_MODE_POSITION, INPUT_MODE_PASSTHROUGH = 3, 1
MAX_LINE_LENGTH = 256
AXIS_COUNT = 2


class Axis:
    def __init__(self):
        self.pos = self.vel = 0.0
        self.input_pos = self.input_vel = self.input_torque = 0.0
        self.state = IDLE
        self.requested_state = UNDEFINED
        self.error = 0
        self.watchdog_timeout = 0.0
        self.enable_watchdog = False
        self.watchdog_left_s = 0.0        # the firmware's watchdog_current_value_, in seconds (0 at boot)
        self.control_mode = CONTROL_MODE_POSITION
        self.input_mode = INPUT_MODE_PASSTHROUGH
        self.commands = 0                 # setpoint commands taken
        self.last_command_s = None        # monotonic time of the last one (what reached the wire, for tests)

    def feed(self):
        self.watchdog_left_s = self.watchdog_timeout


# property -> (attribute, type, writable); types as odrive-interface.yaml declares them
_PROPS = {
    "error": ("error", "flags", True),
    "current_state": ("state", "enum", False),
    "requested_state": ("requested_state", "enum", True),
    "config.watchdog_timeout": ("watchdog_timeout", "float", True),
    "config.enable_watchdog": ("enable_watchdog", "bool", True),
    "encoder.pos_estimate": ("pos", "float", False),
    "encoder.vel_estimate": ("vel", "float", False),
    "controller.input_pos": ("input_pos", "float", True),
    "controller.input_vel": ("input_vel", "float", True),
    "controller.input_torque": ("input_torque", "float", True),
    "controller.config.control_mode": ("control_mode", "enum", True),
    "controller.config.input_mode": ("input_mode", "enum", True),
}
_ROOT_PROPS = {"fw_version_major": FIRMWARE[0], "fw_version_minor": FIRMWARE[1],
               "fw_version_revision": FIRMWARE[2], "hw_version_major": HW[0], "hw_version_minor": HW[1],
               "hw_version_variant": HW[2], "vbus_voltage": 24.0}


def _to_string(v, typ) -> str:
    if typ == "float" or isinstance(v, float):
        return "%f" % v
    return str(int(v))


def _scan(text: str, letter: str, kinds: str) -> list[int | float]:
    """What sscanf("<letter> %u %f ...") gives: the fields it converted, stopping at the first that fails."""
    if not text.startswith(letter):
        return []
    out: list[int | float] = []
    for tok, k in zip(text[len(letter):].split(), kinds):
        try:
            if k == "u":
                n = int(tok)
                out.append(n % (1 << 32))   # %u takes "-1" as 4294967295
            else:
                out.append(float(tok))
        except ValueError:
            break
    return out


class OdriveSim:
    """ODrive firmware 0.5.6's ASCII protocol and axis state machine; no I/O (see serve_pty)."""

    def __init__(self, tau_s: float = 0.01, baud: int = 115200, drop_replies: float = 0.0, seed: int = 0):
        self.axes = [Axis() for _ in range(AXIS_COUNT)]
        self.tau, self.baud, self.drop = tau_s, baud, drop_replies
        self.rng = random.Random(seed)
        self.counters = {"lines": 0, "bad_checksum": 0, "replies": 0, "replies_dropped": 0,
                         "replies_dropped_busy": 0, "long_lines": 0, "cleared": 0}
        self._rx = b""
        self._discarding = False
        self._tx_busy_until = 0.0
        self._out: list[tuple[float, bytes]] = []
        self._last: float | None = None

    # ------------------------------------------------------------------ bytes in, bytes out
    def receive(self, data: bytes, now: float):
        self._rx += data
        while True:
            m = re.search(rb"[\r\n!]", self._rx)
            if m is None:
                break
            line, self._rx = self._rx[:m.start()], self._rx[m.end():]
            if self._discarding:
                self._discarding = False
                continue
            self.process_line(line, now)
        if len(self._rx) >= MAX_LINE_LENGTH:  # too long: drop it and the rest of it up to the next end
            self._rx, self._discarding = b"", True
            self.counters["long_lines"] += 1

    def take_output(self, now: float) -> bytes:
        due = b"".join(b for t, b in self._out if t <= now)
        self._out = [(t, b) for t, b in self._out if t > now]
        return due

    def _respond(self, text: str, use_checksum: bool, now: float):
        body = text.encode("ascii", "replace")[:64]
        if use_checksum:
            cs = 0
            for c in body:
                cs ^= c
            body += b"*%d\r\n" % cs
        else:
            body += b"\r\n"
        body = body[:64]
        self.counters["replies"] += 1
        if self.drop and self.rng.random() < self.drop:
            self.counters["replies_dropped"] += 1
            return
        if now < self._tx_busy_until:   # the previous reply is still going out: this one is lost
            self.counters["replies_dropped_busy"] += 1
            return
        t_send = len(body) * 10 / self.baud if self.baud else 0.0
        self._tx_busy_until = now + t_send
        self._out.append((self._tx_busy_until, body))

    # ------------------------------------------------------------------ ascii_protocol.cpp
    def process_line(self, raw: bytes, now: float):
        self.counters["lines"] += 1
        text = raw.split(b";", 1)[0].decode("ascii", "replace")
        use_checksum = "*" in text
        if use_checksum:
            body, _, cs = text.partition("*")
            c = 0
            for ch in body.encode("ascii", "replace"):
                c ^= ch
            m = re.match(r"\s*(\d+)", cs)
            if m is None or int(m.group(1)) % (1 << 32) != c:
                self.counters["bad_checksum"] += 1
                return
            text = body
        text = text[:MAX_LINE_LENGTH]
        r = lambda s: self._respond(s, use_checksum, now)  # noqa: E731
        cmd = text[:1]
        if cmd in ("p", "q", "v", "c", "t", "u", "f"):
            kinds = {"p": "ufff", "q": "ufff", "v": "uff", "c": "uf", "t": "uf", "u": "u", "f": "u"}[cmd]
            v = _scan(text, cmd, kinds)
            need = 1 if cmd in ("u", "f") else 2
            if len(v) < need:
                return r("invalid command format")
            if v[0] >= AXIS_COUNT:
                return r(f"invalid motor {v[0]}")
            a = self.axes[int(v[0])]   # the %u field
            if cmd == "f":
                return r("%f %f" % (a.pos, a.vel))
            if cmd == "p":
                a.control_mode, a.input_pos = CONTROL_MODE_POSITION, v[1]
                if len(v) >= 3:
                    a.input_vel = v[2]
                if len(v) >= 4:
                    a.input_torque = v[3]
            elif cmd in ("q", "t"):
                a.control_mode, a.input_pos = CONTROL_MODE_POSITION, v[1]
            elif cmd == "v":
                a.control_mode, a.input_vel = 2, v[1]
            elif cmd == "c":
                a.control_mode, a.input_torque = 1, v[1]
            if cmd != "u":
                a.commands += 1
                a.last_command_s = now
            a.feed()
        elif cmd == "h":
            for ln in ("Please see documentation for more details", "", "Available commands syntax reference:",
                       "Position: q axis pos vel-lim I-lim", "Position: p axis pos vel-ff I-ff",
                       "Velocity: v axis vel I-ff", "Torque: c axis T", "",
                       "Properties start at odrive root, such as axis0.requested_state", "Read: r property",
                       "Write: w property value", "", "Save config: ss", "Erase config: se", "Reboot: sr"):
                r(ln)
        elif cmd == "i":
            r("Hardware version: %d.%d-%dV" % HW)
            r("Firmware version: %d.%d.%d" % FIRMWARE)
            r("Serial number: 2065386B4D4D")
        elif cmd == "s":
            if text[1:2] == "c":
                for a in self.axes:
                    a.error = 0
                self.counters["cleared"] += 1
        elif cmd in ("r", "w"):
            # both name a property first: the same two refusals, in the firmware's order
            parts = text[1:].split()
            if text[1:2] not in (" ", "\t") or not parts:
                return r("invalid command format")
            found = self._property(parts[0][:255])
            if found is None:
                return r("invalid property")
            obj, attr, typ, writable = found
            if cmd == "r":
                return r(_to_string(getattr(obj, attr) if obj is not None else _ROOT_PROPS[attr], typ)[:9])
            if not writable or len(parts) < 2 or not self._set(obj, attr, typ, parts[1]):
                return r("not implemented")
        elif cmd == "e":
            v = _scan(text[2:], "l", "ui") if text[1:2] == "s" else []
            if text[1:2] != "s" or len(v) < 2:
                return r("invalid command format")
            if v[0] >= AXIS_COUNT:
                return r(f"invalid motor {v[0]}")
            r(f"encoder set to {v[1]}")
        else:
            r("unknown command")

    def _property(self, name: str):
        if name in _ROOT_PROPS:
            return None, name, "float" if isinstance(_ROOT_PROPS[name], float) else "int", False
        m = re.fullmatch(r"axis(\d)\.(.+)", name)
        if m is None or int(m.group(1)) >= AXIS_COUNT or m.group(2) not in _PROPS:
            return None
        attr, typ, writable = _PROPS[m.group(2)]
        return self.axes[int(m.group(1))], attr, typ, writable

    def _set(self, a: Axis, attr: str, typ: str, value: str) -> bool:
        v: int | float
        try:
            if typ == "float":
                v = float(value)
            else:  # booleans and enums are integers
                v = int(value)
        except ValueError:
            return False
        if typ == "bool":
            a.enable_watchdog = bool(v)   # enabling does not feed: the counter keeps what it had
            return True
        if attr == "requested_state":
            self._request_state(a, int(v))   # an enum: parsed as an integer above
            return True
        setattr(a, attr, v)
        return True

    # ------------------------------------------------------------------ axis.cpp
    def _request_state(self, a: Axis, state: int):
        # run_state_machine_loop: load the task chain, auto-clear only the invalid-state error
        a.error &= ~ERROR_INVALID_STATE
        a.requested_state = UNDEFINED
        if state == CLOSED_LOOP:
            a.feed()                      # AXIS_STATE_CLOSED_LOOP_CONTROL feeds the watchdog
            a.input_pos = a.pos           # start_closed_loop_control: no transient
            a.state = CLOSED_LOOP
        elif state == IDLE:
            a.state = IDLE
        elif state in (2, 3, 4, 6, 7):    # calibrations, index search: pre-calibrated, done at once
            a.state = IDLE
        else:
            a.error |= ERROR_INVALID_STATE
            a.state = IDLE

    def step(self, now: float):
        """One control cycle (or several merged) up to monotonic time ``now``."""
        dt = 0.0 if self._last is None else max(0.0, now - self._last)
        self._last = now
        for a in self.axes:
            if a.enable_watchdog:         # watchdog_check: every cycle, any state
                if a.watchdog_left_s > 0:
                    a.watchdog_left_s = max(0.0, a.watchdog_left_s - dt)
                else:
                    a.error |= ERROR_WATCHDOG_TIMER_EXPIRED
            if a.error and a.state == CLOSED_LOOP:
                a.state = IDLE            # a latched error disarms the axis
            if a.state == CLOSED_LOOP and dt > 0:
                v = (a.input_pos - a.pos) / self.tau + a.input_vel
                a.pos += v * dt
                a.vel = v
            else:
                a.vel = 0.0

    def report(self) -> dict:
        return {"firmware": ".".join(map(str, FIRMWARE)), **self.counters,
                "axes": [{"pos": a.pos, "input_pos": a.input_pos, "state": a.state, "error": a.error,
                          "commands": a.commands, "last_command_s": a.last_command_s} for a in self.axes]}


# kept for callers of the earlier name
Sim = OdriveSim


def serve_pty(sim: OdriveSim, link: str, stopped, on_ready=None) -> None:
    """Run ``sim`` on a new raw pty whose slave ``link`` points to, until ``stopped()``;
    ``on_ready()`` is called once the link exists."""
    master, slave = os.openpty()
    tty.setraw(slave)
    termios.tcsetattr(slave, termios.TCSANOW, termios.tcgetattr(slave))
    tmp = f"{link}.tmp{os.getpid()}"
    if os.path.lexists(tmp):
        os.unlink(tmp)
    os.symlink(os.ttyname(slave), tmp)
    os.replace(tmp, link)
    if on_ready is not None:
        on_ready()
    try:
        while not stopped():
            wait = 0.001
            if sim._out:   # wake when the next reply has gone out at the modelled baud
                wait = min(wait, max(0.0, sim._out[0][0] - time.monotonic()))
            r, _, _ = select.select([master], [], [], wait)
            now = time.monotonic()
            if r:
                try:
                    sim.receive(os.read(master, 4096), now)
                except OSError:
                    pass
            sim.step(now)
            out = sim.take_output(now)
            if out:
                os.write(master, out)
    finally:
        if os.path.islink(link):
            os.unlink(link)


def main(argv=None) -> int:
    from hhr import process
    ap = process.parser("hhr-odrive-sim", __doc__, config=False, bus=False)
    ap.add_argument("--link", required=True, help="symlink to create for the simulated ODrive's pty")
    ap.add_argument("--tau-s", type=float, default=0.01, help="position loop time constant (default 0.01 s)")
    ap.add_argument("--baud", type=int, default=115200,
                    help="reply bit rate: a reply takes 10 bits a byte; one made while the previous is still "
                         "going out is dropped (default 115200; 0: instant)")
    ap.add_argument("--drop-replies", type=float, default=0.0, metavar="P", help="drop this fraction of replies")
    ap.add_argument("--seed", type=int, default=0, help="random seed for --drop-replies")
    ap.add_argument("--report", action="store_true", help="print the final state as one JSON line on exit")
    return process.main("hhr-odrive-sim", ap, lambda proc, a: run(proc, ap, a), argv)


def run(proc, ap, a) -> int:
    if a.tau_s <= 0:
        ap.error("--tau-s must be > 0")
    if not 0 <= a.drop_replies < 1 or a.baud < 0:
        ap.error("--drop-replies must be in [0, 1) and --baud >= 0")
    proc.install_stop_handlers()
    sim = OdriveSim(a.tau_s, a.baud, a.drop_replies, a.seed)
    serve_pty(sim, a.link, lambda: proc.stopped, lambda: print(f"hhr-odrive-sim: ODrive on {a.link} "
                                                              f"(firmware {'.'.join(map(str, FIRMWARE))})", flush=True))
    if a.report:
        print(json.dumps(sim.report()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
