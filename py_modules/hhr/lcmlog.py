"""The one reader of LCM log files (lcm-logger / hhr-logger format) in hhr.

Every tool that reads a log goes through here: ``hhr log info``
(``hhr.busstats``), the drawing report, the study analysis, ``hhr align
calibrate`` and the Foxglove exporter. It streams (the file is memory-mapped
and walked event by event; nothing but the current event is held), and it
never fails silently: a log cut off mid-event or with garbage in it yields
every intact event and records each damaged stretch as a ``Problem`` (byte
offset, bytes skipped, event numbers lost), resynchronising on the next sync
word that starts a plausible event. An event is intact when its header is
plausible and the next event's sync word (or the end of the file) follows it
exactly; one with damaged bytes in it is counted in the damaged stretch, never
yielded.

File format (lcm_eventlog, big-endian), one record per event::

    uint32 sync = 0xEDA1DA01
    int64  event number (the writer counts 0, 1, 2, ...)
    int64  timestamp, us (when the logger received it, wall clock)
    int32  channel length, int32 data length
    channel bytes, data bytes

API::

    from hhr.lcmlog import LogReader
    with LogReader(path, channels={"IMU", "TRIAL"}) as log:   # channels: None = all
        for ev in log:              # Event(number, timestamp, channel, data, offset)
            ...
        log.problems                # [Problem(kind, offset, skipped, lost_events, detail)]
        log.manifest()              # the LOG_MANIFEST message (hhr.msgs.log_manifest_t) or None

``LogReader.iter_raw()`` yields ``(timestamp, channel, data)`` tuples without
building Event objects (the fastest plain iteration); ``read_manifest(path)``
reads only the first events.
"""
from __future__ import annotations

import dataclasses
import mmap
import os
import struct
from pathlib import Path
from typing import Callable, Iterable, Iterator

SYNC = 0xEDA1DA01
SYNC_BYTES = SYNC.to_bytes(4, "big")
_HEADER = struct.Struct(">Iqqii")
HEADER_SIZE = _HEADER.size           # 28 bytes
MAX_CHANNEL = 255                    # LCM allows 63; anything longer is not a header
MAX_DATA = 1 << 30                   # no LCM message is a gigabyte: a bigger length is garbage
MANIFEST_CHANNEL = "LOG_MANIFEST"
# The mapped pages behind the read position are handed back every this many bytes: the file's
# pages read once would otherwise stay in the process's RSS (a 400 MB log, 400 MB of RSS), though
# nothing reads them again (a yielded event's bytes are a copy). Page-cache data is not lost:
# touching a released page again just maps it back.
RELEASE_BYTES = 32 << 20


class LogError(ValueError):
    """The file cannot be read as an LCM log at all (missing, unreadable, not a log)."""


@dataclasses.dataclass(slots=True)
class Event:
    number: int
    timestamp: int
    channel: str
    data: bytes
    offset: int


@dataclasses.dataclass
class Problem:
    kind: str            # "corrupt" (bytes that are no event, skipped) or "truncated" (the file ends mid-event)
    offset: int          # byte offset where the damage starts
    skipped: int         # bytes skipped (for "truncated": the incomplete tail)
    lost_events: int     # event numbers missing across the gap (from the writer's counter), -1 if unknown
    detail: str

    def __str__(self):
        lost = f", {self.lost_events} event(s) lost" if self.lost_events > 0 else ""
        return f"{self.kind} at byte {self.offset}: {self.skipped} bytes skipped{lost} ({self.detail})"


class LogReader:
    """Iterate the events of one LCM log; see the module docstring."""

    def __init__(self, path, channels: Iterable[str] | Callable[[str], bool] | None = None):
        self.path = Path(path)
        self._want: Callable[[str], bool] | None
        if callable(channels):
            self._want = channels
        elif channels is not None:
            wanted = set(channels)
            self._want = wanted.__contains__
        else:
            self._want = None
        self.problems: list[Problem] = []
        self.events = 0            # events read (all channels, wanted or not)
        self.bytes_read = 0        # offset reached
        try:
            self._f = open(self.path, "rb")
        except OSError as e:
            raise LogError(f"{self.path}: cannot read: {e.strerror}") from None
        self.size = os.fstat(self._f.fileno()).st_size
        self._mm = mmap.mmap(self._f.fileno(), 0, access=mmap.ACCESS_READ) if self.size else b""
        head = bytes(self._mm[:4])
        if head and len(head) == 4 and head != SYNC_BYTES and self._mm.find(SYNC_BYTES) < 0:
            self.close()
            raise LogError(f"{self.path}: not an LCM log (starts with {head.hex()}, and no event sync word "
                           f"{SYNC_BYTES.hex()} anywhere)")

    # -- context / cleanup ----------------------------------------------------
    def close(self):
        if isinstance(self._mm, mmap.mmap):
            self._mm.close()
        self._mm = b""
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- iteration --------------------------------------------------------
    def __iter__(self) -> Iterator[Event]:
        for off, num, ts, ch, data in self._walk():
            yield Event(num, ts, ch, data, off)

    def iter_raw(self) -> Iterator[tuple[int, str, bytes]]:
        """(timestamp, channel, data) of each wanted event: no per-event object."""
        for _off, _num, ts, ch, data in self._walk():
            yield ts, ch, data

    def _walk(self):
        mm, size, unpack, want = self._mm, self.size, _HEADER.unpack_from, self._want
        names: dict[bytes, str] = {}
        wanted: dict[bytes, bool] = {}
        pos = 0
        last_num = None
        self.problems = []
        self.events = 0
        n = 0
        pending = None          # the corrupt stretch just skipped, until the next good event
        released = 0            # mapped bytes before this (page-aligned) are released
        release = getattr(mm, "madvise", None) if hasattr(mmap, "MADV_DONTNEED") else None
        while pos < size:
            if size - pos < HEADER_SIZE:
                self._truncated(pos, size - pos, f"{size - pos} bytes left, an event header is {HEADER_SIZE}")
                pos = size
                break
            sync, num, ts, clen, dlen = unpack(mm, pos)
            end = pos + HEADER_SIZE + clen + dlen
            if sync != SYNC or not (0 < clen <= MAX_CHANNEL) or not (0 <= dlen <= MAX_DATA):
                pos = self._resync(pos, "no event header here" if sync != SYNC
                                   else f"implausible lengths (channel {clen}, data {dlen})")
                pending = self.problems[-1]
                if pos < 0:
                    pos = size
                    break
                continue
            if end > size:
                # the header is whole but its event runs past the end: cut off, unless garbage made the
                # lengths up and a real event follows (then it is corruption, handled by the resync)
                if mm.find(SYNC_BYTES, pos + 4) < 0:
                    self._truncated(pos, size - pos, f"event {num} needs {end - pos} bytes, "
                                    f"{size - pos} are in the file")
                    pos = size
                    break
                pos = self._resync(pos, f"event {num}'s lengths run past the end of the file")
                pending = self.problems[-1]
                if pos < 0:
                    pos = size
                    break
                continue
            if size - end >= 4 and mm[end:end + 4] != SYNC_BYTES:
                # no header where the next event should start: this event's bytes (or the ones after
                # it) are damaged; it is not yielded (a garbled payload must not pass for data)
                pos = self._resync(pos, f"event {num} is not followed by an event header")
                pending = self.problems[-1]
                if pos < 0:
                    pos = size
                    break
                continue
            if pending is not None:
                # the first good event after a gap: the writer's counter says how many were lost
                if last_num is not None:
                    pending.lost_events = max(num - last_num - 1, 0)
                pending = None
            last_num = num
            cb = mm[pos + HEADER_SIZE:pos + HEADER_SIZE + clen]
            n += 1
            if want is not None:
                w = wanted.get(cb)
                if w is None:
                    w = wanted[cb] = bool(want(cb.decode("utf-8", "replace")))
                if not w:
                    pos = end
                    continue
            ch = names.get(cb)
            if ch is None:
                ch = names[cb] = cb.decode("utf-8", "replace")
            data = mm[pos + HEADER_SIZE + clen:end]
            off = pos
            pos = end
            self.events = n
            self.bytes_read = pos
            if release is not None and pos - released >= RELEASE_BYTES and pos - pos % mmap.PAGESIZE > released:
                upto = pos - pos % mmap.PAGESIZE
                release(mmap.MADV_DONTNEED, released, upto - released)
                released = upto
            yield off, num, ts, ch, data
        self.events = n
        self.bytes_read = pos

    def _truncated(self, pos, skipped, detail):
        self.problems.append(Problem("truncated", pos, skipped, -1, detail))

    def _resync(self, pos, detail) -> int:
        nxt = self._mm.find(SYNC_BYTES, pos + 1)
        while nxt >= 0:
            # a sync word inside garbage is only a resync point if a plausible header follows
            if self.size - nxt >= HEADER_SIZE:
                _s, _num, _ts, clen, dlen = _HEADER.unpack_from(self._mm, nxt)
                if 0 < clen <= MAX_CHANNEL and 0 <= dlen <= MAX_DATA and nxt + HEADER_SIZE + clen + dlen <= self.size:
                    break
            else:
                break
            nxt = self._mm.find(SYNC_BYTES, nxt + 1)
        skipped = (nxt if nxt >= 0 else self.size) - pos
        self.problems.append(Problem("corrupt", pos, skipped, -1, detail + ("" if nxt >= 0 else "; no event after it")))
        return nxt

    # -- the manifest -----------------------------------------------------
    def manifest(self):
        """The LOG_MANIFEST message if the log has one among its first events, else None."""
        return read_manifest(self.path)


def read_manifest(path, look_at: int = 50):
    """The log's manifest (``hhr.msgs.log_manifest_t``) from its first ``look_at`` events, or None."""
    from hhr import msgs
    with LogReader(path) as log:
        for i, ev in enumerate(log):
            if ev.channel == MANIFEST_CHANNEL:
                try:
                    return msgs.log_manifest_t.decode(ev.data)
                except Exception:
                    return None
            if i >= look_at:
                break
    return None


def write_event(f, number: int, timestamp: int, channel: str, data: bytes):
    """Append one event to an open binary file (for tests and tools that build logs)."""
    cb = channel.encode()
    f.write(_HEADER.pack(SYNC, number, timestamp, len(cb), len(data)) + cb + data)
