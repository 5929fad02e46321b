"""The LCM bus as every hhr Python process uses it.

* ``Bus`` wraps ``lcm.LCM``: typed subscriptions that decode once, count and
  report malformed messages instead of raising through LCM's C callback.
* ``SeqGaps`` counts the messages a channel lost from its sequence number
  (``seq``, or ``frame`` for rigid bodies); every ``Bus`` subscription keeps
  one per channel, so every Python consumer reports ``missed:<CHANNEL>``.
* ``StatusReporter`` publishes this process's ``RIG_STATUS`` once a second of
  *bus* time (the clock the process takes from its input messages), with one
  ``sub:<channel>`` counter per subscription (messages received on it), so a
  rig can be checked for who reads what (``hhr.truth``: no TRUTH_* reader but
  the declared scorers).
"""
from __future__ import annotations

import os
import socket
import sys
from collections import Counter
from typing import Any, Callable, TypeVar, Union, cast

import lcm

M = TypeVar("M")   # a message type (an lcm-gen class: decode(bytes) -> M)
# a handler of one channel, or of a pattern (its channel first)
Handler = Union[Callable[[M], None], Callable[[str, M], None]]

# TTL 0 keeps traffic on this host; a 4 MiB receive buffer absorbs a scheduling
# hiccup of a busy receiver at the 1 kHz IMU rate (the kernel caps it at rmem_max).
SUBSCRIPTION_QUEUE = 10000
DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304"


class BusError(RuntimeError):
    """The bus cannot be opened or subscribed to (every main exits 1 on it: hhr.process)."""


def lcm_url(url: str | None = None) -> str:
    """The LCM URL: an explicit one, else $LCM_DEFAULT_URL, else LCM's default on loopback TTL 0."""
    return url or os.environ.get("LCM_DEFAULT_URL") or DEFAULT_URL


def _bus_numbered() -> frozenset[str]:
    """The types whose ``seq`` the publishing Bus sets: every type with a ``seq`` field except those whose
    number is the source's own sample counter (``imu_t``: a gap on the serial line shows; ``paint_update_t``)."""
    from hhr import msgs
    return frozenset(n for n, cls in msgs.TYPES.items()
                     if "seq" in getattr(cls, "__slots__", ()) and n not in ("imu_t", "paint_update_t"))


BUS_NUMBERED = _bus_numbered()


def seq_of(msg):
    """The message's sequence number (``seq``; ``frame`` of a rigid body), or None if its type has none."""
    seq = getattr(msg, "seq", None)
    if seq is None and type(msg).__name__ == "rigid_body_t":
        seq = msg.frame
    return seq


class SeqGaps:
    """Messages lost on one channel, from its sequence numbers (+1 per message).

    ``missed``: numbers skipped after the first message seen; ``before_first``:
    the first number seen (a publisher counts from 0, so a listener that was
    there from the start missed that many); ``restarts``: the number went
    back (the publisher started again); ``repeated``: the same number again.
    """

    __slots__ = ("first", "last", "missed", "restarts", "repeated")

    def __init__(self):
        self.first = self.last = None
        self.missed = self.restarts = self.repeated = 0

    def add(self, seq: int) -> int:
        """Take one number; returns how many were lost just before it."""
        seq = int(seq)
        if self.last is None:
            self.first = self.last = seq
            return 0
        if seq == self.last:
            self.repeated += 1
            return 0
        if seq < self.last:
            self.restarts += 1
            self.last = seq
            return 0
        gap = seq - self.last - 1
        self.missed += gap
        self.last = seq
        return gap

    @property
    def before_first(self) -> int:
        return max(0, self.first) if self.first is not None else 0


class Bus:
    """A typed view of one LCM instance. ``Bus("memq://")`` is LCM's in-process provider: what it
    publishes it receives itself, with no socket (node tests share one with the program under test)."""

    def __init__(self, url: str | None = None, name: str = "hhr"):
        self.url = lcm_url(url)
        try:
            self.lc = lcm.LCM(self.url)
        except Exception as e:  # lcm raises a bare RuntimeError with little detail
            raise BusError(f"cannot open LCM bus {self.url!r}: {e}") from e
        self.name = name
        self.bad: Counter[str] = Counter()        # channel -> malformed messages received
        self.received: Counter[str] = Counter()   # channel -> messages decoded
        self.seq: dict[str, SeqGaps] = {}   # channel -> its sequence gaps (types with a seq/frame field)
        self.last_error = ""
        self._handler_error: BaseException | None = None
        self.subscriptions: Counter = Counter()  # subscribed channel (or pattern) -> messages decoded
        self.closed = False
        self._published: dict[str, int] = {}   # channel -> messages of a bus-numbered type published

    def subscribe(self, channel: str, cls: type[M], handler: Handler[M], raw: bool = False):
        """Call ``handler(msg)`` (or ``handler(channel, msg)`` for regex channels) for each message.

        A payload that does not decode as ``cls`` is counted in ``bad`` and
        reported on stderr once per channel, never passed on. Typed: ``handler`` takes ``cls``
        (``bus.subscribe("IMU", imu_t, on_imu)`` with ``def on_imu(m: imu_t) -> None``).
        """
        decode = cast(Any, cls).decode        # lcm-gen classes: decode(bytes) -> an instance
        call = cast(Callable[..., None], handler)

        def _cb(ch, data):
            try:
                msg = data if raw else decode(data)
            except Exception as e:
                self.bad[ch] += 1
                self.last_error = f"malformed {cls.__name__} on {ch}: {e}"
                if self.bad[ch] == 1:
                    print(f"{self.name}: {self.last_error} (counting further ones)", file=sys.stderr)
                return
            self.received[ch] += 1
            self.subscriptions[channel] += 1
            if not raw:
                seq = seq_of(msg)
                if seq is not None:
                    gaps = self.seq.get(ch)
                    if gaps is None:
                        gaps = self.seq[ch] = SeqGaps()
                    gaps.add(seq)
            try:
                if "*" in channel or "." in channel:
                    call(ch, msg)
                else:
                    call(msg)
            except BaseException as e:  # never throw through LCM's C callback
                self._handler_error = e
        sub = self.lc.subscribe(channel, _cb)
        if sub is None:  # liblcm could not set up its receive socket (it printed why)
            raise BusError(f"cannot subscribe to {channel!r} on {self.url}: LCM refused "
                           f"(is another program bound to its port?)")
        # LCM queues 30 messages per subscription by default: 30 ms at 1 kHz,
        # less than a busy machine can deschedule us for. Messages are small.
        sub.set_queue_capacity(SUBSCRIPTION_QUEUE)
        self.subscriptions[channel] += 0
        return sub

    def unsubscribe(self, sub):
        self.lc.unsubscribe(sub)

    def publish(self, channel: str, msg) -> None:
        """Encode and publish. A message of a bus-numbered type (``seq`` that is not the source's own
        counter: every type but ``imu_t`` and ``paint_update_t``) gets ``seq`` = 0, 1, 2, ... per channel
        here, so every publisher numbers its messages the same way and no consumer trusts one that didn't."""
        if type(msg).__name__ in BUS_NUMBERED:
            n = self._published.get(channel, 0)
            msg.seq = n & 0x7FFFFFFF
            self._published[channel] = n + 1
        self.lc.publish(channel, msg.encode())

    def close(self) -> None:
        """No more messages: ``handle`` returns False at once and every hhr.process loop on this
        bus ends (a node test ends the program it runs on a shared ``memq://`` bus so)."""
        self.closed = True

    def handle(self, timeout_s: float) -> bool:
        """Handle at most one message, waiting up to ``timeout_s``; re-raises handler errors here."""
        if self.closed:
            return False
        try:
            n = self.lc.handle_timeout(max(0, int(timeout_s * 1000)))
        except OSError:
            # liblcm returns -1 when a signal interrupts its select(); the
            # caller's loop checks its own stop flag
            return False
        if self._handler_error is not None:
            e, self._handler_error = self._handler_error, None
            raise e
        return n > 0

    def drain(self, timeout_s: float = 0.0) -> int:
        """Handle every message already waiting (the first wait up to ``timeout_s``)."""
        n = 0
        while self.handle(timeout_s if n == 0 else 0):
            n += 1
        return n

    def fileno(self) -> int:
        return self.lc.fileno()


class StatusReporter:
    """Publishes ``process_status_t`` on RIG_STATUS once per ``period_s`` of the given clock."""

    def __init__(self, bus: Bus, process: str, rig: str | None = None, period_s: float = 1.0,
                 channel: str = "RIG_STATUS"):
        from hhr.msgs import process_status_t
        self._cls = process_status_t
        # Under the rig runner, report under the command id (see hhr rig status).
        self.bus, self.process, self.channel = bus, os.environ.get("HHR_PROCESS", process), channel
        self.rig = rig if rig is not None else os.environ.get("HHR_RIG", "")
        self.period_us = int(period_s * 1e6)
        self.counters: Counter = Counter()
        self.message = ""
        self._next_us: int | None = None
        self._start_us: int | None = None  # uptime_s: now_us since the first report
        self.host = socket.gethostname()

    def count(self, name: str, n: int = 1):
        self.counters[name] += n

    def maybe_publish(self, now_us: int, state: int | None = None) -> bool:
        """Publish if a period of ``now_us`` (bus time) has passed since the last report."""
        if self._next_us is not None and now_us < self._next_us:
            return False
        self._next_us = now_us + self.period_us
        self.publish(now_us, state)
        return True

    def publish(self, now_us: int, state: int | None = None):
        m = self._cls()
        m.utime = int(now_us)
        m.rig, m.process, m.host, m.reporter = self.rig, self.process, self.host, self.process
        m.state = self._cls.STATE_RUNNING if state is None else state
        m.pid = os.getpid()
        # uptime_s in the process's own time (bus time; a driver's clock), as
        # hhr::StatusReporter: time since the first report. The rig runner's
        # own status of the processes it started is wall time.
        if self._start_us is None:
            self._start_us = int(now_us)
        m.uptime_s = (int(now_us) - self._start_us) * 1e-6
        m.message = self.message
        values = dict(self.counters)
        for ch, n in self.bus.bad.items():
            values[f"bad:{ch}"] = n
        for ch, g in self.bus.seq.items():   # always there for a channel with numbers, 0 included
            values[f"missed:{ch}"] = g.missed
        for ch, n in self.bus.subscriptions.items():
            values[f"sub:{ch}"] = n
        names = sorted(values)
        m.n_counters = len(names)
        m.counter_name = names
        m.counter_value = [int(values[k]) for k in names]
        self.bus.publish(self.channel, m)
