"""Host <-> device clock mapping from PING/PONG round trips, as NTP does.

Each exchange gives four times: t1 host send, t2 device receive, t3 device
send, t4 host receive. Then (RFC 5905)

    offset  theta = ((t2 - t1) + (t3 - t4)) / 2      device clock minus host clock
    delay   delta = (t4 - t1) - (t3 - t2)            round trip spent on the link

and theta is exact when the two directions take equally long; its error is at
most delta / 2. The device's crystal drifts (tens of ppm), so the offset is a
line in host time: theta(h) = theta0 + drift * (h - h_ref), fitted by least
squares over the recent exchanges whose delay is near the minimum (NTP's
clock filter keeps the low-delay samples because queueing only ever adds
delay), once they span 5 s; until then the drift keeps its last value.
A single exchange is enough to map times (drift then taken as the last known,
else 0), so after a reconnect the link is usable after one round trip.

The fit moves whenever a better exchange arrives or the drift fit takes over,
and mapping device times straight through it would make them jump (an IMU
stream into a Kalman filter would see a 5 ms sample period come out as 4 or
6 ms, or time running backwards). So, as NTP does with the system clock, the
times are mapped through a *published* mapping that stays continuous: a
correction up to ``step_us`` is slewed in at ``slew`` (500 ppm, NTP's rate:
1 ms in 2 s), a larger one (the first exchanges of a start-up on a loaded host,
a device clock that jumped) is stepped at once and counted in ``steps``.
Mapped times are then monotonic and change rate by at most ``slew``.

Pure functions and a small class; no I/O.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np


def offset_delay(t1: float, t2: float, t3: float, t4: float) -> tuple[float, float]:
    """NTP offset (device - host) and round-trip delay of one exchange, in the inputs' unit."""
    return ((t2 - t1) + (t3 - t4)) / 2.0, (t4 - t1) - (t3 - t2)


def fit_offset_line(host_mid: np.ndarray, offset: np.ndarray, delay: np.ndarray,
                    prior_drift: float = 0.0, min_span_us: float = 5e6,
                    slack_us: float = 100.0) -> tuple[float, float, float]:
    """Offset line theta(h) = theta0 + drift * (h - h_ref) from the exchanges with near-minimal delay.

    Arrays of shape (n,). Queueing only ever adds delay, and an exchange's
    offset is wrong by at most half its delay, so only the exchanges within
    ``slack_us`` (or half the minimum, if larger) of the minimum delay are
    used. Their least-squares line gives the drift once they span
    ``min_span_us``; before that the drift is ``prior_drift`` and the offset
    is the minimum-delay exchange's. Returns (theta0 at h_ref, drift, h_ref).
    """
    if len(host_mid) == 0:
        raise ValueError("no samples")
    dmin = float(np.min(delay))
    good = delay <= dmin + max(slack_us, 0.5 * dmin)
    h, o = host_mid[good], offset[good]
    h_ref = float(host_mid[-1])
    if len(h) >= 4 and float(np.ptp(h)) >= min_span_us:
        A = np.stack([np.ones_like(h), h - h_ref], axis=1)
        (theta0, drift), *_ = np.linalg.lstsq(A, o, rcond=None)
        return float(theta0), float(drift), h_ref
    best = int(np.argmin(delay))
    return float(offset[best] + prior_drift * (h_ref - host_mid[best])), prior_drift, h_ref


@dataclass
class SyncState:
    theta0_us: float
    drift: float
    h_ref_us: float
    rtt_us: float
    samples: int


@dataclass
class _Segment:
    """The published mapping from host time ``h0`` on: the fit's offset line less a correction
    ``e0`` (at h0) that shrinks at the slew rate until the published offset meets the fit."""
    h0: float
    e0: float
    theta0: float
    drift: float
    h_ref: float
    slew: float

    def fit(self, h: float) -> float:
        return self.theta0 + self.drift * (h - self.h_ref)

    def h_met(self) -> float:
        return self.h0 + abs(self.e0) / self.slew

    def left(self, h: float) -> float:
        """The part of the correction not slewed in yet at host time h (before h0: the slewing line extended back)."""
        if self.e0 == 0.0:
            return 0.0
        return math.copysign(max(0.0, abs(self.e0) - self.slew * (h - self.h0)), self.e0)

    def offset(self, h: float) -> float:
        return self.fit(h) - self.left(h)

    def dev0(self) -> float:
        return self.h0 + self.offset(self.h0)

    def host(self, dev: float) -> float:
        """Inverse of h + offset(h) (piecewise linear, increasing: |slew + drift| << 1)."""
        hm = self.h_met()
        if self.e0 != 0.0 and dev < hm + self.fit(hm):
            # dev = h + theta0 + drift (h - h_ref) - e0 + sgn(e0) slew (h - h0)
            sg = math.copysign(self.slew, self.e0)
            return (dev - self.theta0 + self.drift * self.h_ref + self.e0 + sg * self.h0) / (1.0 + self.drift + sg)
        return (dev - self.theta0 + self.drift * self.h_ref) / (1.0 + self.drift)


class ClockSync:
    """Keeps the recent exchanges, the fitted mapping and the continuous published one."""

    def __init__(self, window: int = 64, max_age_us: float = 60e6, step_us: float = 2000.0,
                 slew: float = 500e-6, segments: int = 64):
        self.window = window
        self.max_age_us = max_age_us
        self.step_us = step_us
        self.slew = slew
        self._s: deque = deque(maxlen=window)
        self.state: SyncState | None = None
        self._last_drift = 0.0
        # the published mapping's recent pieces (one per exchange: ~6 s at 10 Hz), so a frame stamped
        # before an exchange but read after it maps as its neighbours did
        self._seg: deque = deque(maxlen=segments)
        self.steps = 0  # corrections too large to slew, applied at once

    def reset(self):
        """Forget the samples (the device may have rebooted), keep the drift as a prior."""
        if self.state is not None:
            self._last_drift = self.state.drift
        self._s.clear()
        self._seg.clear()
        self.state = None

    @property
    def synced(self) -> bool:
        return self.state is not None

    def add(self, t1: int, t2: int, t3: int, t4: int) -> SyncState:
        theta, delta = offset_delay(t1, t2, t3, t4)
        if delta < 0:
            delta = 0.0  # the device's t3 - t2 exceeded the round trip: clocks ticking at different rates
        self._s.append(((t1 + t4) / 2.0, theta, delta))
        while self._s and self._s[-1][0] - self._s[0][0] > self.max_age_us:
            self._s.popleft()
        a = np.asarray(self._s, dtype=float)
        prior = self.state.drift if self.state is not None else self._last_drift
        theta0, drift, h_ref = fit_offset_line(a[:, 0], a[:, 1], a[:, 2], prior_drift=prior)
        self.state = SyncState(theta0, drift, h_ref, float(np.min(a[:, 2])), len(self._s))
        self._publish(self.state, float(t4))
        return self.state

    def _publish(self, s: SyncState, h_now: float):
        """Continue the published mapping from h_now towards the new fit ``s`` (slew), or step to it."""
        new = _Segment(h_now, 0.0, s.theta0_us, s.drift, s.h_ref_us, self.slew)
        if self._seg:
            last = self._seg[-1]
            new.h0 = max(h_now, last.h0)
            e = new.fit(new.h0) - last.offset(new.h0)
            if abs(e) > self.step_us:
                self.steps += 1
                self._seg.clear()
            else:
                new.e0 = e
        self._seg.append(new)

    def correction_left_us(self, host_us: float) -> float:
        """How far the published mapping is still from the fit at host_us (being slewed in)."""
        return self._seg_by_host(host_us).left(host_us)

    def consistent(self, t1: int, t2: int, t3: int, t4: int, tol_us: float = 20_000.0) -> bool:
        """Whether an exchange agrees with the current mapping (within half its delay + tol_us).

        After a reconnect this tells a device whose clock ran on (a cable
        hiccup: keep the fitted mapping) from one that rebooted (start over).
        """
        if self.state is None:
            return False
        theta, delta = offset_delay(t1, t2, t3, t4)
        h = (t1 + t4) / 2.0
        s = self.state
        return abs(theta - (s.theta0_us + s.drift * (h - s.h_ref_us))) <= max(delta, 0.0) / 2 + tol_us

    def host_to_dev(self, host_us: float) -> int:
        """Device time at host time host_us, through the published (continuous) mapping."""
        return int(round(host_us + self._seg_by_host(host_us).offset(host_us)))

    def dev_to_host(self, dev_us: float) -> int:
        """Host time at device time dev_us, through the published (continuous) mapping."""
        self._need()
        seg = self._seg[0]
        for x in reversed(self._seg):
            if x.dev0() <= dev_us:
                seg = x
                break
        return int(round(seg.host(dev_us)))

    def _seg_by_host(self, host_us: float) -> _Segment:
        self._need()
        for x in reversed(self._seg):
            if x.h0 <= host_us:
                return x
        return self._seg[0]  # before the oldest piece kept: its line, extended back

    def _need(self) -> SyncState:
        if self.state is None:
            raise RuntimeError("clock not synced yet")
        return self.state
