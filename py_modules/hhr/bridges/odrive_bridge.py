"""hhr-odrive-bridge: JOINT_CMD -> ODrive position commands, encoder read-back -> JOINT_STATE.

For the five-axis robot's three delta motors on ODrive controllers (firmware
0.5.6), over ODrive's ASCII protocol (odrive_ascii.py). Each JOINT_CMD angle
becomes a ``p`` command in motor turns with a velocity feed-forward from the
change since the previous command; ``f`` read-back becomes JOINT_STATE (a
round of every axis at most every 1/``feedback_hz``).

Replies are tied to their requests: one request that expects a reply is in
flight per drive at a time (``p``, ``u``, ``sc``, ``w`` expect none and go out
at once); a reply of another shape, a refusal ("invalid command format",
"invalid motor N", "invalid property", "not implemented", "unknown command")
or a reply with a bad checksum is counted and never applied; a request
unanswered for ``reply_timeout_s`` is counted lost and the drive is resynced
(a probe whose answer no other request can have, ``r hhr.sync`` ->
"invalid property"; replies before it are discarded) before the next request.

Safety is the drive's own watchdog: at connect the bridge writes
``watchdog_timeout_s``, feeds it (enabling does not feed it) and enables it;
every ``p`` feeds it. When JOINT_CMD stops for ``input_timeout_s`` the bridge
stops sending and the drives drop to idle by themselves (and latch the
watchdog error). When commands resume, or while commands flow and a drive
reports an axis not in closed loop or an axis error, the bridge re-arms it:
feed, ``sc`` (clear errors: writing requested_state clears only the
invalid-state error), feed, ``requested_state`` closed loop; counted
(``rearms``, ``axis<k>_rearms``) and said in RIG_STATUS's message, at most
every ``rearm_interval_s``. Survives unplug/replug of either drive. A driver:
"now" is the host clock.

Only the watchdog and invalid-state errors are the bridge's to clear. Any other
axis error (motor, encoder, controller, DC bus...) is a fault: the bridge stops
commanding that axis at once (no ``p``, no feed, no re-arm; the other axes go
on, their drive's errors then cleared per axis, never with ``sc``), names it in
RIG_STATUS (``axis<k>_fault``, ``faulted_axes`` and the message) and keeps it so
until the drive reports the fault gone: cleared at the drive by a person
(odrivetool), the drive power-cycled, or SIGUSR1 to the bridge, which writes
``axis<k>.error 0`` to each faulted axis (the operator's "clear faults").

JOINT_STATE goes out only while every axis is under control as far as the
bridge knows: commands flowing, closed loop requested since its drive last
stopped and not read back otherwise since, none faulted. A consumer (the
drawing planner's readiness) never takes an idle or faulted arm for one that
follows its commands; the rounds held back are counted
(``joint_state_held_not_ready``).
"""
from __future__ import annotations

import math
import os
import select
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass, field

import serial

from hhr import config as cfgmod
from hhr.bridges.codecs import odrive_ascii as oa
from hhr.bridges.serial_link import ReconnectingSerial

CLOSED_LOOP = 8
ERROR_INVALID_STATE, ERROR_WATCHDOG = 0x1, 0x800
OWN_ERRORS = ERROR_INVALID_STATE | ERROR_WATCHDOG   # what the bridge's re-arm may clear; the rest is a fault


@dataclass
class AxisConfig:
    joint: int = 0               # index into joint_cmd2_t.angle
    port: str = ""               # serial device of the ODrive that drives it
    axis: int = 0                # 0 or 1 on that ODrive
    turns_per_rad: float = 1.0 / (2 * math.pi)  # motor turns per joint radian (gearing)
    sign: float = 1.0
    offset_turns: float = 0.0    # motor position at joint angle 0 (from calibration)
    max_vel_ff: float = 20.0     # turns/s: a feed-forward beyond this is a glitch, clipped

    def validate(self):
        if self.axis not in (0, 1):
            raise ValueError(f"axis: must be 0 or 1, got {self.axis}")
        if self.sign not in (-1.0, 1.0):
            raise ValueError(f"sign: must be 1 or -1, got {self.sign}")
        if self.turns_per_rad <= 0:
            raise ValueError("turns_per_rad: must be > 0")
        if not self.port:
            raise ValueError("port: missing")


@dataclass
class OdriveBridgeConfig:
    axes: list[AxisConfig] = field(default_factory=list)
    baud: int = 115200
    command_hz: float = 250.0      # 3 axes x ~30 B at 250 Hz fits USB CDC easily, UART at 921600
    feedback_hz: float = 100.0     # JOINT_STATE >= 100 Hz
    state_poll_hz: float = 2.0     # axis state/error read-back for RIG_STATUS and the re-arm
    watchdog_timeout_s: float = 0.2
    input_timeout_s: float = 0.1   # JOINT_CMD older than this: stop commanding (the drives' watchdog trips)
    reply_timeout_s: float = 0.05  # a request unanswered this long is lost (the drive is then resynced)
    rearm_interval_s: float = 0.5  # at most one re-arm of a drive this often
    checksum: bool = True
    reconnect_poll_s: float = 0.01
    joint_cmd_channel: str = "JOINT_CMD"
    joint_state_channel: str = "JOINT_STATE"
    realtime_priority: int = 0     # > 0: SCHED_FIFO at this priority if the machine permits (a driver on a shared host)
    process: str = "odrive-bridge"

    def validate(self):
        if not 0 <= self.realtime_priority <= 99:
            raise ValueError(f"realtime_priority: 0 (off) or 1-99, got {self.realtime_priority}")
        if not self.axes:
            raise ValueError("axes: at least one [[axes]] entry is needed")
        seen = set()
        for a in self.axes:
            if (a.port, a.axis) in seen:
                raise ValueError(f"axes: {a.port} axis {a.axis} listed twice")
            seen.add((a.port, a.axis))
        for k in ("command_hz", "feedback_hz", "state_poll_hz", "watchdog_timeout_s", "input_timeout_s",
                  "reply_timeout_s", "rearm_interval_s"):
            if getattr(self, k) <= 0:
                raise ValueError(f"{k}: must be > 0")


REARM_SETTLE_S = 0.05            # polls asked this soon after a re-arm are not believed
ERROR_READ_WAIT_S = 0.25         # commands resumed: wait this long at most for the axes' errors before re-arming
SYNC_PROBE = "r hhr.sync"          # no such property: the only request answered "invalid property"
# a request that expects a reply: (kind, key: the axis index it is for, None for the sync probe, body)
Request = tuple[str, int | None, str]
InFlight = tuple[str, int | None, str, float]   # ... and when it was sent (monotonic s)


class OdrivePort(ReconnectingSerial):
    """One ODrive on one serial device: line I/O, one reply-expecting request in flight, resync, reconnects.

    ``request(kind, key, body)`` queues a request that expects a reply (kind "f": "<pos> <vel>"; any other
    kind is a read: one value); ``send(body)`` writes a command that expects none. ``replies()`` returns
    (kind, key, body) for each request answered, and (kind, key, None) for each one lost or refused.
    """

    def __init__(self, path: str, baud: int, checksum: bool, poll_s: float, reply_timeout_s: float = 0.05):
        super().__init__(path, baud, poll_s)
        self.cs, self.reply_timeout_s = checksum, reply_timeout_s
        self.buf = b""
        self.queue: deque[Request] = deque()    # waiting to be sent
        self.inflight: InFlight | None = None
        self.need_sync = False
        self.last_refusal = ""

    def on_connect(self) -> None:
        self.buf, self.queue, self.inflight = b"", deque(), None
        self.need_sync = True          # whatever the drive still had to say is not ours

    def on_lost(self) -> None:
        self.queue, self.inflight = deque(), None

    def _write(self, body: str) -> bool:
        if self.ser is None:
            return False
        try:
            self.ser.write(oa.line(body, self.cs))
            return True
        except serial.SerialTimeoutException:
            self.counts["tx_timeouts"] += 1
        except (serial.SerialException, OSError) as e:
            self.lost(str(e))
        return False

    def send(self, body: str):
        """A command without a reply (p, u, sc, w): out at once."""
        self._write(body)

    def request(self, kind: str, key: int, body: str) -> bool:
        """Queue a request that expects a reply; False (counted) if the same one is still waiting."""
        if self.ser is None:
            return False
        if (self.inflight is not None and self.inflight[:2] == (kind, key)) or \
                any(q[:2] == (kind, key) for q in self.queue):
            self.counts["requests_coalesced"] += 1
            return False
        self.queue.append((kind, key, body))
        return True

    def busy(self) -> bool:
        return self.inflight is not None or bool(self.queue)

    def _pump(self, out: list):
        now = time.monotonic()
        if self.inflight is not None and now - self.inflight[3] > self.reply_timeout_s:
            kind, key, _, _ = self.inflight
            self.inflight = None
            self.need_sync = True
            if kind == "sync":
                self.counts["sync_timeouts"] += 1
            else:
                self.counts["lost_replies"] += 1
                out.append((kind, key, None))
        if self.inflight is None and self.ser is not None:
            if self.need_sync:
                if self._write(SYNC_PROBE):
                    self.inflight = ("sync", None, SYNC_PROBE, now)
                    self.counts["resyncs"] += 1
            elif self.queue:
                kind, key, body = self.queue.popleft()
                if self._write(body):
                    self.inflight = (kind, key, body, now)
                else:
                    # not sent (a write timeout: the drive's end is not reading; or the drive is gone):
                    # lost, never answered. Part of the line may be out: resync before the next request.
                    # (It used to vanish here, and the feedback round waiting for it never ended.)
                    self.counts["requests_not_sent"] += 1
                    self.need_sync = True
                    out.append((kind, key, None))

    def _matches(self, kind: str, body: str) -> bool:
        if kind == "f":
            try:
                oa.parse_feedback(body)
                return True
            except oa.OdriveError:
                return False
        return body != "" and " " not in body      # a read: one value

    def _on_line(self, raw: bytes, out: list):
        try:
            text = raw.decode("ascii")
            body, cs = oa.split_checksum(text.strip())
            if self.cs and cs is None:
                raise oa.OdriveError(f"reply {text!r} without the checksum its request asked for")
            body = oa.parse_reply(text)
        except (UnicodeDecodeError, oa.OdriveError):
            self.counts["bad_replies"] += 1
            self._fail_inflight(out)   # it may have been the answer: the request is lost, resync
            return
        infl = self.inflight
        if infl is not None and infl[0] == "sync":
            if body == "invalid property":
                self.inflight, self.need_sync = None, False
            else:
                self.counts["replies_discarded_in_resync"] += 1
            return
        ref = oa.refusal(body)
        if ref is not None:
            self.last_refusal = body
            if infl is not None and infl[0] != "f" and ref in ("invalid property", "not implemented"):
                # the read's own refusal, or a write's before it: either way the read has no value
                self.counts["reads_refused"] += 1
                self._fail_inflight(out)
            else:
                self.counts[f"drive_refused:{ref}"] += 1   # answers a command that has no reply
            return
        if infl is None:
            self.counts["unexpected_replies"] += 1
            self.need_sync = True
            return
        if not self._matches(infl[0], body):
            self.counts["unmatched_replies"] += 1
            self._fail_inflight(out)
            return
        self.inflight = None
        out.append((infl[0], infl[1], body))

    def _fail_inflight(self, out: list):
        if self.inflight is not None and self.inflight[0] != "sync":
            out.append((self.inflight[0], self.inflight[1], None))
        self.inflight = None
        self.need_sync = True

    def replies(self) -> list:
        """(kind, key, body) for each request answered, (kind, key, None) for each lost; sends the next."""
        out: list = []
        if self.ser is None:
            return out
        try:
            n = self.ser.in_waiting
            if n:
                self.buf += self.ser.read(n)
        except (serial.SerialException, OSError, TypeError) as e:
            self.lost(str(e))
            return out
        while b"\n" in self.buf:
            raw, self.buf = self.buf.split(b"\n", 1)
            self._on_line(raw, out)
        if len(self.buf) > 256:        # no line end in sight: noise
            self.counts["bad_replies"] += 1
            self.buf = b""
            self._fail_inflight(out)
        self._pump(out)
        return out


AXIS_ERRORS = {0x1: "invalid state", 0x2: "DC bus undervoltage", 0x4: "DC bus overvoltage",
               0x20: "motor disarmed", 0x40: "motor failed", 0x100: "encoder failed", 0x200: "controller failed",
               0x800: "watchdog timer expired"}


def describe_error(err: int) -> str:
    names = [n for bit, n in AXIS_ERRORS.items() if err & bit]
    return f"0x{err:x}" + (f" ({', '.join(names)})" if names else "")


def open_ports(cfg: OdriveBridgeConfig) -> dict[str, OdrivePort]:
    """One OdrivePort per drive the axes name (in the order first named): the bridge's links, which
    its main builds and hands in. Nothing is opened yet: a port connects (and reconnects) in ``step``."""
    return {p: OdrivePort(p, cfg.baud, cfg.checksum, cfg.reconnect_poll_s, cfg.reply_timeout_s)
            for p in dict.fromkeys(a.port for a in cfg.axes)}


class OdriveBridge:
    """The drives' driver, given its links as hhr-serial-bridge's Bridge(cfg, bus, link) is: ``ports`` maps
    each drive the axes name (``AxisConfig.port``) to its OdrivePort (``open_ports(cfg)``, or a test's)."""

    def __init__(self, cfg: OdriveBridgeConfig, bus, ports: dict[str, OdrivePort]):
        from hhr import msgs
        from hhr.bus import StatusReporter
        self.cfg, self.bus, self.msgs = cfg, bus, msgs
        named = list(dict.fromkeys(a.port for a in cfg.axes))
        missing = [p for p in named if p not in ports]
        if missing:
            raise ValueError(f"ports: no OdrivePort for {', '.join(missing)} (named by the axes)")
        wrong = [f"{p} (the port opens {ports[p].path})" for p in named if ports[p].path != p]
        if wrong:
            raise ValueError(f"ports: each drive's OdrivePort must open the device the axes name: {', '.join(wrong)}")
        self.ports = {p: ports[p] for p in named}
        self.status = StatusReporter(bus, cfg.process)
        self.last_cmd = None          # (host utime received, angles)
        self.prev_cmd = None          # (cmd utime, angles) for the feed-forward
        self.vel_ff = [0.0] * len(cfg.axes)
        self.armed = {p: False for p in self.ports}   # closed loop requested since the commands (re)started
        self.unarmed_at = {p: time.monotonic() for p in self.ports}   # when armed last went False
        self.next_rearm = {p: 0.0 for p in self.ports}
        self.next_cmd = self.next_fb = self.next_poll = 0.0
        self.fb: dict = {}
        self.fb_wait: set = set()     # axes of the feedback round still unanswered
        self.fb_failed = False        # an axis of this round was lost: no JOINT_STATE from it
        self.fb_t = 0
        self.poll_t: dict = {}        # (kind, axis) -> when the poll was queued
        self.read_t: dict = {}        # (kind, axis) -> when the poll whose value is held was queued
        self.rearmed_at: dict = {}    # port -> when it was last re-armed
        self.axis_state: dict = {}
        self.axis_error: dict = {}
        self.faulted: dict = {}       # axis -> the error that latched it (not commanded until cleared)
        bus.subscribe(cfg.joint_cmd_channel, msgs.joint_cmd2_t, self.on_joint_cmd)

    def on_joint_cmd(self, m):
        need = max(a.joint for a in self.cfg.axes) + 1
        if m.n != len(m.angle) or m.n < need:
            self.status.count("joint_cmd_rejected")
            self.status.message = f"JOINT_CMD with {m.n} angles, need {need}"
            return
        if not all(math.isfinite(x) for x in m.angle):
            self.status.count("joint_cmd_rejected")
            self.status.message = "JOINT_CMD angle not finite"
            return
        angles = [m.angle[a.joint] for a in self.cfg.axes]
        if self.prev_cmd is not None and m.utime > self.prev_cmd[0]:
            dt = (m.utime - self.prev_cmd[0]) * 1e-6
            for i, a in enumerate(self.cfg.axes):
                v = a.sign * (angles[i] - self.prev_cmd[1][i]) / dt * a.turns_per_rad
                self.vel_ff[i] = max(-a.max_vel_ff, min(a.max_vel_ff, v))
        self.prev_cmd = (m.utime, angles)
        self.last_cmd = (time.time_ns() // 1000, angles)
        self.status.count("joint_cmd_in")

    def axes_on(self, port: OdrivePort):
        return [(i, a) for i, a in enumerate(self.cfg.axes) if a.port == port.path]

    def on_connect(self, port: OdrivePort):
        # firmware 0.5.6: enabling the watchdog does not feed it (it would trip at once): set, feed, enable
        for _, a in self.axes_on(port):
            port.send(f"w axis{a.axis}.config.watchdog_timeout {self.cfg.watchdog_timeout_s}")
            port.send(f"u {a.axis}")
            port.send(f"w axis{a.axis}.config.enable_watchdog 1")
        self.disarm(port.path)  # ask for closed loop again with the next command

    def disarm(self, path: str):
        """Closed loop is no longer known: the next command re-arms, after reading each axis's error."""
        if self.armed[path]:
            self.unarmed_at[path] = time.monotonic()
        self.armed[path] = False

    def fresh(self) -> bool:
        return self.last_cmd is not None and time.time_ns() // 1000 - self.last_cmd[0] < self.cfg.input_timeout_s * 1e6

    def rearm(self, port: OdrivePort, why: str) -> str:
        """Feed, clear every error (sc), feed, request closed loop: what 0.5.6 needs after a watchdog trip."""
        mono = time.monotonic()
        self.next_rearm[port.path] = mono + self.cfg.rearm_interval_s
        self.rearmed_at[port.path] = mono
        axes = [(i, a) for i, a in self.axes_on(port) if i not in self.faulted]
        for _, a in axes:
            port.send(f"u {a.axis}")
        if len(axes) == len(self.axes_on(port)):
            port.send("sc")
        else:   # sc would clear a faulted axis's error too: the healthy axes' only
            for _, a in axes:
                port.send(f"w axis{a.axis}.error 0")
        for i, a in axes:
            port.send(f"u {a.axis}")
            port.send(f"w axis{a.axis}.requested_state {CLOSED_LOOP}")
            self.status.count(f"axis{i}_rearms")
            self.axis_error.pop(i, None)
            self.axis_state.pop(i, None)
        self.armed[port.path] = True
        self.next_poll = min(self.next_poll, mono + REARM_SETTLE_S + 0.01)   # read the state back soon
        self.status.count("rearms")
        self.status.count("closed_loop_requests")
        return f"{os.path.basename(port.path)}: {why}: errors cleared (sc), closed loop requested"

    def needs_rearm(self, port: OdrivePort) -> str | None:
        if not self.armed[port.path]:
            return self.resumed_why(port)
        for i, _ in self.axes_on(port):
            if i in self.faulted:
                continue
            if self.axis_error.get(i):
                return f"axis {i} error {describe_error(self.axis_error[i])}"
            if i in self.axis_state and self.axis_state[i] != CLOSED_LOOP:
                if self.read_t.get(("error", i), -1.0) < self.read_t.get(("state", i), 0.0):
                    # idle, and why not yet read: a re-arm (sc) now would clear a fault unseen
                    if port.request("error", i, f"r axis{self.cfg.axes[i].axis}.error"):
                        self.poll_t[("error", i)] = time.monotonic()
                    self.status.count("rearms_waiting_error_read")
                    return None
                return f"axis {i} in state {self.axis_state[i]}, not closed loop"
        return None

    def resumed_why(self, port: OdrivePort) -> str | None:
        """Commands resumed: read each axis's error first (sc would clear a fault unseen, and the reason the
        drive stopped belongs in the message); None while a read is outstanding, for at most
        ERROR_READ_WAIT_S (a drive that does not answer is re-armed all the same, and that is said)."""
        since = self.unarmed_at[port.path]
        unread = [i for i, _ in self.axes_on(port) if i not in self.faulted
                  and self.read_t.get(("error", i), -1.0) < since]
        if unread and time.monotonic() - since < ERROR_READ_WAIT_S:
            for i in unread:
                if port.request("error", i, f"r axis{self.cfg.axes[i].axis}.error"):
                    self.poll_t[("error", i)] = time.monotonic()
            self.status.count("rearms_waiting_error_read")
            return None
        found = [f"axis {i} error {describe_error(self.axis_error[i])}" for i, _ in self.axes_on(port)
                 if i not in self.faulted and i not in unread and self.axis_error.get(i)]
        return "commands resumed" + (f" ({', '.join(found)})" if found else "") + \
            (f" (errors of axes {unread} not read)" if unread else "")

    def periodic(self):
        mono = time.monotonic()
        if self.fresh() and mono >= self.next_cmd:
            self.next_cmd = mono + 1.0 / self.cfg.command_hz
            said = []    # every drive re-armed in this period, in one message
            for path, port in self.ports.items():
                if port.ser is None:
                    continue
                why = self.needs_rearm(port)
                if why is not None and mono >= self.next_rearm[path]:
                    said.append(self.rearm(port, why))
            if said:
                self.status.message = "; ".join(said)
            for i, a in enumerate(self.cfg.axes):
                if i in self.faulted:
                    continue
                turns = oa.joint_to_turns(self.last_cmd[1][i], a.turns_per_rad, a.sign, a.offset_turns)
                self.ports[a.port].send(oa.position_cmd(a.axis, turns, self.vel_ff[i]))
            self.status.count("commands_out")
        elif not self.fresh() and any(self.armed.values()):
            for p in self.armed:
                self.disarm(p)  # gone quiet: the drives' watchdog takes them to idle
            self.status.count("input_timeouts")
        if mono >= self.next_fb:
            if self.fb_wait:
                self.status.count("feedback_rounds_late")   # the last round is still being answered
                self.next_fb = mono + 0.2 / self.cfg.feedback_hz
            else:
                self.next_fb = mono + 1.0 / self.cfg.feedback_hz
                self.fb, self.fb_failed, self.fb_t = {}, False, time.time_ns() // 1000
                for i, a in enumerate(self.cfg.axes):
                    if self.ports[a.port].request("f", i, f"f {a.axis}"):
                        self.fb_wait.add(i)
                    else:
                        self.fb_failed = True   # that drive is down: no complete round
                if not self.fb_wait:
                    self.finish_round()
        if mono >= self.next_poll:
            self.next_poll = mono + 1.0 / self.cfg.state_poll_hz
            for i, a in enumerate(self.cfg.axes):
                for kind, prop in (("state", "current_state"), ("error", "error")):
                    if self.ports[a.port].request(kind, i, f"r axis{a.axis}.{prop}"):
                        self.poll_t[(kind, i)] = mono

    def on_reply(self, kind, i, body):
        a = self.cfg.axes[i]
        if kind in ("state", "error"):
            if body is None:
                return
            if self.poll_t.get((kind, i), 0.0) < self.rearmed_at.get(a.port, -1.0) + REARM_SETTLE_S:
                # asked before the last re-arm, or so soon after it that the drive's state machine may not
                # have taken the requested state yet: says nothing now
                self.status.count("stale_polls")
                return
            try:
                v = int(body)
            except ValueError:
                self.status.count("bad_replies")
                return
            (self.axis_state if kind == "state" else self.axis_error)[i] = v
            self.read_t[(kind, i)] = self.poll_t.get((kind, i), 0.0)
            if kind == "error":
                self.on_axis_error(i, v)
            return
        if i not in self.fb_wait:
            self.status.count("unexpected_feedback")
            return
        self.fb_wait.discard(i)
        if body is None:
            self.status.count("feedback_lost")
            self.fb_failed = True
        else:
            try:
                pos, vel = oa.parse_feedback(body)
                self.fb[i] = (oa.turns_to_joint(pos, a.turns_per_rad, a.sign, a.offset_turns),
                              vel / (a.sign * a.turns_per_rad))
            except oa.OdriveError:
                self.status.count("bad_feedback")
                self.fb_failed = True
        if not self.fb_wait:
            self.finish_round()

    def fault_text(self, i: int) -> str:
        a = self.cfg.axes[i]
        return (f"axis {i} (joint {a.joint}, {os.path.basename(a.port)} axis{a.axis}) error "
                f"{describe_error(self.faulted[i])}: not commanded until the error is cleared")

    def on_axis_error(self, i: int, err: int):
        """An error read back: a fault latches the axis; its fault bits gone release it."""
        if err & ~OWN_ERRORS:
            if i not in self.faulted:
                self.faulted[i] = err
                self.status.count(f"axis{i}_faults")
                print(f"hhr-odrive-bridge: {self.fault_text(i)}", file=sys.stderr, flush=True)
            self.faulted[i] = err
        elif i in self.faulted:
            del self.faulted[i]
            self.status.counters.pop(f"axis{i}_fault", None)
            self.status.count(f"axis{i}_faults_cleared")
            port = self.ports[self.cfg.axes[i].port]
            self.disarm(port.path)             # re-armed (closed loop) with the next command
            self.unarmed_at[port.path] = -1.0  # its error was just read
            self.next_rearm[port.path] = 0.0
            self.status.message = f"axis {i}: error cleared at the drive: re-armed with the next command"
            print(f"hhr-odrive-bridge: {self.status.message}", file=sys.stderr, flush=True)

    def clear_faults(self):
        """The operator's "clear faults" (SIGUSR1): axis<k>.error 0 to each faulted axis; released when
        the drive reads back clear."""
        for i in self.faulted:
            a = self.cfg.axes[i]
            self.ports[a.port].send(f"w axis{a.axis}.error 0")
            self.status.count("fault_clears_sent")

    def ready(self) -> bool:
        """Every axis under control as far as the bridge knows: commands flowing, closed loop requested
        since the drive last stopped (armed) and not read back otherwise since, none faulted."""
        if self.faulted or not self.fresh():
            return False
        for i, a in enumerate(self.cfg.axes):
            known = self.axis_state.get(i, CLOSED_LOOP if self.armed[a.port] else None)
            if known != CLOSED_LOOP:
                return False
        return True

    def finish_round(self):
        """Every axis of the feedback round answered or lost: one JOINT_STATE if all answered and
        every axis is in closed loop."""
        if self.fb_failed or len(self.fb) != len(self.cfg.axes):
            self.status.count("joint_state_skipped")
        elif not self.ready():
            self.status.count("joint_state_held_not_ready")
        else:
            m = self.msgs.joint_state2_t()
            m.utime, m.n = self.fb_t, len(self.cfg.axes)
            m.angle = [self.fb[k][0] for k in range(m.n)]
            m.vel = [self.fb[k][1] for k in range(m.n)]
            self.bus.publish(self.cfg.joint_state_channel, m)
            self.status.count("joint_state_out")
        self.fb, self.fb_failed = {}, False

    def step(self, timeout_s: float):
        for p in self.ports.values():
            if p.try_connect():
                self.on_connect(p)
        fds = [self.bus.fileno()] + [p.fileno() for p in self.ports.values() if p.fileno() is not None]
        r, _, _ = select.select(fds, [], [], timeout_s)
        if self.bus.fileno() in r:
            self.bus.drain()
        self.periodic()
        for p in self.ports.values():
            was_up = p.ser is not None
            for kind, i, body in p.replies():
                self.on_reply(kind, i, body)
            if was_up and p.ser is None and self.fb_wait:   # unplugged mid-round: the round is lost
                self.fb_wait -= {i for i, _ in self.axes_on(p)}
                self.fb_failed = True
                if not self.fb_wait:
                    self.finish_round()
        now = time.time_ns() // 1000
        if self.status._next_us is None or now >= self.status._next_us:
            for path, p in self.ports.items():
                for k, v in p.counts.items():
                    self.status.counters[f"{os.path.basename(path)}:{k}"] = v
            self.status.counters["lost_replies"] = sum(p.counts["lost_replies"] for p in self.ports.values())
            for i, s in self.axis_state.items():
                self.status.counters[f"axis{i}_state"] = s
            for i, e in self.axis_error.items():
                self.status.counters[f"axis{i}_error"] = e
            self.status.counters["drives_up"] = sum(p.ser is not None for p in self.ports.values())
            self.status.counters["faulted_axes"] = len(self.faulted)
            for i, e in self.faulted.items():
                self.status.counters[f"axis{i}_fault"] = e
            if self.faulted:   # a fault stays in the message while it lasts
                self.status.message = "; ".join(self.fault_text(i) for i in sorted(self.faulted))
            self.status.maybe_publish(now)


def main(argv=None, bus=None) -> int:
    from hhr import process
    ap = process.parser("hhr-odrive-bridge", __doc__, config_required=True,
                        config_help="TOML config with [[axes]] (config/robots/five_axis_odrive.toml)")
    return process.main("hhr-odrive-bridge", ap, run, argv, bus)


def run(proc, a) -> int:
    cfg = cfgmod.load(OdriveBridgeConfig, a.config, a.set)
    # under other load the command and feedback rounds then keep their rate (drawing-hw on a loaded
    # host at normal or the rig's priority: 40 JOINT_STATE/s with gaps of a second, the drives'
    # watchdog tripping every second)
    rt = proc.request_realtime(cfg.realtime_priority)
    bus = proc.open_bus(a.lcm_url, name=cfg.process)
    bridge = OdriveBridge(cfg, bus, open_ports(cfg))
    bridge.status.counters["rt_priority"] = rt
    clear = []
    signal.signal(signal.SIGUSR1, lambda *_: clear.append(1))   # clear latched axis faults
    print(f"hhr-odrive-bridge: {len(cfg.axes)} axes on {', '.join(bridge.ports)}", flush=True)
    while not proc.stopped:
        bridge.step(0.002)
        if clear:
            clear.clear()
            bridge.clear_faults()
    return 0


if __name__ == "__main__":
    sys.exit(main())
