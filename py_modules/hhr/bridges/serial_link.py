"""One serial link to a robot's firmware: framing, sequence numbers, reconnects, health counters.

``SerialLink`` owns the pyserial port. It never raises on a lost device: a
failed read or write closes the port and counts a disconnect, and ``poll()``
reopens it (every ``reconnect_poll_s``) once the device node is back. Every
frame that fails a check is counted by reason in the reader and dropped.
"""
from __future__ import annotations

import os
import time
from collections import Counter

import serial

from hhr.bridges.codecs import protocol as p


class SerialLink:
    def __init__(self, port: str, baud: int = 115200, reconnect_poll_s: float = 0.002):
        self.port_name, self.baud, self.reconnect_poll_s = port, baud, reconnect_poll_s
        self.ser: serial.Serial | None = None
        self.reader = p.FrameReader()
        self.counts: Counter = Counter()
        self.last_error = ""
        self._seq = 0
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
        self.next_try = now + self.reconnect_poll_s
        if not os.path.exists(self.port_name):
            return False
        try:
            s = serial.Serial(self.port_name, self.baud, timeout=0, write_timeout=0.05)
        except (serial.SerialException, OSError) as e:
            self.last_error = f"cannot open {self.port_name}: {e}"
            return False
        try:
            s.reset_input_buffer()  # whatever the device sent while nobody listened is stale
            s.write(b"\x00")        # ends any partial frame in the device's receiver
        except (serial.SerialException, OSError) as e:
            self.last_error = f"{self.port_name}: {e}"
            s.close()
            return False
        self.ser = s
        self.reader.reset()
        self.counts["connects"] += 1
        self.connected_at = time.monotonic()
        return True

    def _lost(self, why: str):
        self.last_error = f"link lost: {why}"
        self.counts["disconnects"] += 1
        try:
            if self.ser is not None:
                self.ser.close()
        except (serial.SerialException, OSError):
            pass
        self.ser = None
        self.reader.reset()
        self.next_try = time.monotonic() + self.reconnect_poll_s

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
            self._lost(str(e))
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
            self._lost(str(e))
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

    def close(self):
        if self.ser is not None:
            self.ser.close()
            self.ser = None
