"""One serial link to a robot's firmware: framing, sequence numbers, reconnects, health counters.

``SerialLink`` owns the pyserial port. It never raises on a lost device: a
failed read or write closes the port and counts a disconnect, and
``try_connect()`` reopens it (every ``reconnect_poll_s``) once the device node
is back (``ReconnectingSerial``, which hhr-odrive-bridge's ports are too).
Every frame that fails a check is counted by reason in the reader and dropped.
"""
from __future__ import annotations

import os
import time
from collections import Counter

import serial

from hhr.bridges.codecs import protocol as p


class ReconnectingSerial:
    """One serial device that comes and goes (a USB adapter unplugged, a simulator restarted): opened
    once its node exists, tried at most every ``poll_s``; a failed read or write closes it and counts a
    disconnect (``lost``), after which ``try_connect`` opens it again. Never raises on a lost device.
    The protocol on top (SerialLink's frames, hhr-odrive-bridge's OdrivePort lines) resets its own state
    in ``on_connect`` / ``on_lost``."""

    def __init__(self, path: str, baud: int, poll_s: float):
        self.path, self.baud, self.poll_s = path, baud, poll_s
        self.ser: serial.Serial | None = None
        self.counts: Counter = Counter()
        self.last_error = ""
        self.next_try = 0.0  # time.monotonic() of the next attempt to open the port while it is closed
        self.connected_at: float | None = None  # time.monotonic() of the last (re)connect

    @property
    def connected(self) -> bool:
        return self.ser is not None

    def fileno(self) -> int | None:
        return self.ser.fileno() if self.ser is not None else None

    def try_connect(self) -> bool:
        """Open the port if it is closed and the retry time has come; True if it just connected."""
        if self.ser is not None:
            return False
        now = time.monotonic()
        if now < self.next_try:
            return False
        self.next_try = now + self.poll_s
        if not os.path.exists(self.path):
            return False
        try:
            s = serial.Serial(self.path, self.baud, timeout=0, write_timeout=0.05)
        except (serial.SerialException, OSError) as e:
            self.last_error = f"cannot open {self.path}: {e}"
            return False
        try:
            s.reset_input_buffer()  # whatever the device sent while nobody listened is stale
            self.on_open(s)
        except (serial.SerialException, OSError) as e:
            self.last_error = f"{self.path}: {e}"
            s.close()
            return False
        self.ser = s
        self.on_connect()
        self.counts["connects"] += 1
        self.connected_at = time.monotonic()
        return True

    def lost(self, why: str = "") -> None:
        """The device went away (a read or write failed): close, count, retry after ``poll_s``."""
        self.last_error = f"link lost: {why}"
        self.counts["disconnects"] += 1
        try:
            if self.ser is not None:
                self.ser.close()
        except (serial.SerialException, OSError):
            pass
        self.ser = None
        self.next_try = time.monotonic() + self.poll_s
        self.on_lost()

    def close(self):
        if self.ser is not None:
            self.ser.close()
            self.ser = None

    # the protocol's hooks
    def on_open(self, s: serial.Serial) -> None:
        """Write what a port just opened needs before it counts as connected (nothing here)."""

    def on_connect(self) -> None:
        """A new connection: whatever the protocol held from the last one is stale."""

    def on_lost(self) -> None:
        """The connection is gone: drop what waited on it."""


class SerialLink(ReconnectingSerial):
    def __init__(self, port: str, baud: int = 115200, reconnect_poll_s: float = 0.002):
        super().__init__(port, baud, reconnect_poll_s)
        self.reader = p.FrameReader()
        self._seq = 0

    def on_open(self, s: serial.Serial) -> None:
        s.write(b"\x00")        # ends any partial frame in the device's receiver

    def on_connect(self) -> None:
        self.reader.reset()

    def on_lost(self) -> None:
        self.reader.reset()

    def send(self, msg) -> bool:
        """Encode and write one message; False (and counted) when the link is down or the write failed."""
        if self.ser is None:
            self.counts["tx_dropped_link_down"] += 1
            return False
        frame = p.encode_frame(msg, self._seq)
        self._seq = (self._seq + 1) & 0xFF
        try:
            self.ser.write(frame)
        except serial.SerialTimeoutException:
            self.counts["tx_timeouts"] += 1
            return False
        except (serial.SerialException, OSError) as e:
            self.lost(str(e))
            return False
        self.counts["tx_frames"] += 1
        return True

    def read(self) -> list:
        """Whatever frames have arrived (non-blocking): a list of (seq, msg)."""
        if self.ser is None:
            return []
        try:
            data = self.ser.read(self.ser.in_waiting or 1)
        except (serial.SerialException, OSError, TypeError) as e:
            self.lost(str(e))
            return []
        if not data:
            return []
        return self.reader.feed(data)

    def health(self) -> dict:
        """Counters for RIG_STATUS: connects, disconnects, rx_ok, rx_bad_<reason>, rx_lost, tx_*."""
        h = dict(self.counts)
        h["link_up"] = int(self.connected)
        h["rx_ok"] = self.reader.ok
        h["rx_lost"] = self.reader.lost
        for k in p.ERRORS:
            h[f"rx_bad_{k}"] = self.reader.errors.get(k, 0)
        return h
