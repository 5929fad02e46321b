"""hhr-odrive-sim: a simulated ODrive (two axes) speaking the ASCII protocol on a pseudo-terminal.

Each axis follows its position setpoint (plus velocity feed-forward) with a
first-order lag of ``--tau-s``; its watchdog (enabled with
``w axis<N>.config.enable_watchdog 1``) drops the axis to idle when neither
``p`` nor ``u`` arrived within ``axis<N>.config.watchdog_timeout`` seconds,
as the firmware does. For the ODrive bridge's tests; ``--link PATH`` becomes a
symlink to the pty. A line with a wrong checksum gets no answer and no effect.
"""
from __future__ import annotations

import argparse
import os
import select
import signal
import sys
import termios
import time
import tty

from hhr.bridges import odrive_ascii as oa

IDLE, CLOSED_LOOP = 1, 8


class Axis:
    def __init__(self):
        self.pos = self.vel = 0.0
        self.setpoint = 0.0
        self.vel_ff = 0.0
        self.state = IDLE
        self.watchdog_timeout = 0.0
        self.watchdog_enabled = False
        self.fed = time.monotonic()
        self.error = 0
        self.commands = 0


class Sim:
    def __init__(self, tau_s: float):
        self.axes = [Axis(), Axis()]
        self.tau = tau_s
        self.bad_lines = 0

    def step(self, dt: float):
        now = time.monotonic()
        for a in self.axes:
            if a.state == CLOSED_LOOP and a.watchdog_enabled and now - a.fed > a.watchdog_timeout:
                a.state, a.error = IDLE, 0x800  # AXIS_ERROR_WATCHDOG_TIMER_EXPIRED
            if a.state == CLOSED_LOOP:
                a.setpoint += a.vel_ff * dt
                v = (a.setpoint - a.pos) / self.tau
                a.pos += v * dt
                a.vel = v
            else:
                a.vel = 0.0

    def handle(self, raw: str) -> str | None:
        body, cs = oa.split_checksum(raw.strip())
        if cs is not None and cs != oa.checksum(body):
            self.bad_lines += 1
            return None
        reply = self._do(body.split())
        if reply is None:
            return None
        return f"{reply}*{oa.checksum(reply)}" if cs is not None else reply

    def _axis(self, s: str) -> Axis | None:
        try:
            return self.axes[int(s)]
        except (ValueError, IndexError):
            return None

    def _do(self, w: list[str]) -> str | None:
        if not w:
            return None
        if w[0] == "p" and len(w) >= 3 and (a := self._axis(w[1])):
            a.setpoint = float(w[2])
            a.vel_ff = float(w[3]) if len(w) > 3 else 0.0
            a.fed = time.monotonic()
            a.commands += 1
            return None
        if w[0] == "u" and len(w) == 2 and (a := self._axis(w[1])):
            a.fed = time.monotonic()
            return None
        if w[0] == "f" and len(w) == 2 and (a := self._axis(w[1])):
            return f"{a.pos:.6f} {a.vel:.6f}"
        if w[0] in ("r", "w") and len(w) >= 2 and w[1].startswith("axis") and "." in w[1]:
            a = self._axis(w[1][4:w[1].index(".")])
            prop = w[1][w[1].index(".") + 1:]
            if a is None:
                return "invalid property"
            fields = {"config.watchdog_timeout": "watchdog_timeout", "config.enable_watchdog": "watchdog_enabled",
                      "requested_state": "state", "current_state": "state", "error": "error",
                      "encoder.pos_estimate": "pos"}
            if prop not in fields:
                return "invalid property"
            if w[0] == "r":
                v = getattr(a, fields[prop])
                return str(int(v) if isinstance(v, bool) else v)
            if len(w) != 3:
                return "invalid command format"
            v = w[2]
            if prop == "config.watchdog_timeout":
                a.watchdog_timeout = float(v)
            elif prop == "config.enable_watchdog":
                a.watchdog_enabled = v in ("1", "True", "true")
                a.fed = time.monotonic()
            elif prop == "requested_state":
                a.state = int(v)
                a.error = 0
                a.fed = time.monotonic()
                a.setpoint = a.pos
            elif prop == "error":
                a.error = int(v)
            return None
        return "unknown command"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hhr-odrive-sim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--link", required=True, help="symlink to create for the simulated ODrive's pty")
    ap.add_argument("--tau-s", type=float, default=0.01, help="position loop time constant (default 0.01 s)")
    a = ap.parse_args(argv)
    if a.tau_s <= 0:
        ap.error("--tau-s must be > 0")
    master, slave = os.openpty()
    tty.setraw(slave)
    attrs = termios.tcgetattr(slave)
    termios.tcsetattr(slave, termios.TCSANOW, attrs)
    tmp = f"{a.link}.tmp{os.getpid()}"
    if os.path.lexists(tmp):
        os.unlink(tmp)
    os.symlink(os.ttyname(slave), tmp)
    os.replace(tmp, a.link)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    sim = Sim(a.tau_s)
    print(f"hhr-odrive-sim: ODrive on {a.link}", flush=True)
    buf = b""
    last = time.monotonic()
    while not stop:
        r, _, _ = select.select([master], [], [], 0.001)
        now = time.monotonic()
        sim.step(now - last)
        last = now
        if r:
            buf += os.read(master, 4096)
            while b"\n" in buf:
                ln, buf = buf.split(b"\n", 1)
                try:
                    reply = sim.handle(ln.decode("ascii", "replace"))
                except (ValueError, oa.OdriveError):
                    sim.bad_lines += 1
                    reply = "invalid command format"
                if reply is not None:
                    os.write(master, (reply + "\n").encode())
    os.unlink(a.link)
    return 0


if __name__ == "__main__":
    sys.exit(main())
