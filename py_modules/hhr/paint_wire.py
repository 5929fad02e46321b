"""Paint state on the bus as small updates (``paint_update_t`` on PAINT_STATE).

The whole state (paint and required density per cell, ~17k cells for the
plate) was 134 kB a message: over UDP's 64 kB, so LCM's multicast sends it in
fragments and one lost fragment loses the message, and every consumer must
drain 1.3 MB/s of it; under load a third were lost, uncounted. An update instead carries

* the cells whose *published* (quantised) paint changed in the last
  ``resend`` updates, so losing fewer than ``resend`` updates in a row costs
  nothing, and
* a rolling refresh slice (paint and required) that covers every cell once
  per ``refresh_s``, so a consumer that lost more, or started late, is exact
  again after one cycle.

Paint is quantised (``count * quantum``); the encoder computes the metrics
from the quantised paint, so the viewer, the planner and the scoring (which
rebuild the state with ``PaintMirror``) all see the same paint as the
metrics in the message. A few kB an update instead of 134.

``PaintEncoder`` is the publisher's side (hhr-paint); ``PaintMirror`` the
consumer's: it applies updates in order, counts the updates it missed (the
``seq`` gaps) and knows whether its picture is complete.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

QUANTUM = 2.0 ** -12           # relative density per count: 8.0 (eight doses) fits an int16
COUNT_MAX = 32767


def quantise(x, quantum: float = QUANTUM) -> np.ndarray:
    """Counts of ``quantum``, clipped to 0..COUNT_MAX (NaN: 0)."""
    x = np.nan_to_num(np.asarray(x, float), nan=0.0)
    return np.clip(np.rint(x / quantum), 0, COUNT_MAX).astype(np.int16)


class PaintEncoder:
    """Makes ``paint_update_t`` messages from a paint array (one per call of ``update``).

    ``metrics(paint)`` is called with the quantised (published) paint and must
    return a dict with coverage, mse, overspray, score.
    """

    def __init__(self, mesh: str, required, metrics, refresh_updates: int = 20, resend: int = 3,
                 quantum: float = QUANTUM):
        if resend < 1 or refresh_updates < 1:
            raise ValueError(f"paint wire: resend={resend} and refresh_updates={refresh_updates} must be >= 1")
        self.mesh, self.metrics, self.quantum = mesh, metrics, float(quantum)
        self.required = quantise(required, quantum)
        self.n = len(self.required)
        self.resend = int(resend)
        self.slice = max(1, math.ceil(self.n / refresh_updates))
        self.seq = -1
        self.counts = np.zeros(self.n, np.int16)            # what was published last
        self.changed_at = np.full(self.n, -(1 << 30), np.int64)   # seq of each cell's last published change
        self.refresh_next = 0
        self.saturated = 0                                  # cells at COUNT_MAX in the last update

    def published(self) -> np.ndarray:
        """The paint as the last update published it (what every consumer rebuilds)."""
        return self.counts.astype(float) * self.quantum

    def update(self, paint, utime: int):
        from hhr.msgs import paint_update_t
        paint = np.asarray(paint, float)
        if paint.shape != (self.n,):
            raise ValueError(f"paint wire: {paint.size} paint values for {self.n} cells")
        self.seq += 1
        q = quantise(paint, self.quantum)
        self.saturated = int(np.count_nonzero(q == COUNT_MAX))
        self.changed_at[q != self.counts] = self.seq
        self.counts = q
        m = paint_update_t()
        m.utime, m.seq, m.mesh, m.n_cells = int(utime), self.seq, self.mesh, self.n
        m.quantum, m.resend = self.quantum, self.resend
        cells = np.nonzero(self.changed_at > self.seq - self.resend)[0]
        m.n_changed, m.changed_cell, m.changed_paint = len(cells), cells.tolist(), q[cells].tolist()
        idx = (self.refresh_next + np.arange(min(self.slice, self.n))) % max(self.n, 1)
        self.refresh_next = int((self.refresh_next + len(idx)) % max(self.n, 1))
        m.refresh_first, m.n_refresh = int(idx[0]) if len(idx) else 0, len(idx)
        m.refresh_paint, m.refresh_required = q[idx].tolist(), self.required[idx].tolist()
        for k, v in self.metrics(self.published()).items():
            if k in ("coverage", "mse", "overspray", "score"):
                setattr(m, k, float(v))
        return m


def full_update(utime: int, mesh: str, paint, required, seq: int = 0, metrics: dict | None = None,
                quantum: float = QUANTUM):
    """One update that carries every cell (a test feed, a tool): a mirror is complete after it."""
    from hhr.msgs import paint_update_t
    q, r = quantise(paint, quantum), quantise(required, quantum)
    m = paint_update_t()
    m.utime, m.seq, m.mesh, m.n_cells, m.quantum, m.resend = int(utime), int(seq), mesh, len(q), quantum, 1
    m.n_changed, m.changed_cell, m.changed_paint = 0, [], []
    m.refresh_first, m.n_refresh, m.refresh_paint, m.refresh_required = 0, len(q), q.tolist(), r.tolist()
    for k, v in (metrics or {}).items():
        setattr(m, k, float(v))
    return m


class PaintMirror:
    """A consumer's copy of the publisher's paint, rebuilt from ``paint_update_t``.

    Counters: ``received``, ``missed`` (updates lost: seq gaps, including those
    before the first one received), ``recovered`` (lost updates whose changes a
    later update repeated), ``restarts`` (the publisher started again: its seq
    went back, or the mesh changed), ``duplicates`` (the same seq again:
    ignored), ``bad`` (malformed updates, not applied).
    ``paint_complete``: every cell's paint is the publisher's; ``complete``:
    the required density too.
    """

    def __init__(self):
        self.mesh: str | None = None
        self.n = 0
        self.last_seq = -1
        self.utime = 0
        self.paint = np.zeros(0)
        self.required = np.zeros(0)
        self._paint_known = np.zeros(0, bool)
        self._req_known = np.zeros(0, bool)
        self.metrics = {"coverage": 0.0, "mse": 0.0, "overspray": 0.0, "score": 0.0}
        self.received = self.missed = self.recovered = self.restarts = self.bad = self.duplicates = 0
        self.last_error = ""

    @property
    def paint_complete(self) -> bool:
        return self.n > 0 and bool(self._paint_known.all())

    @property
    def complete(self) -> bool:
        return self.paint_complete and bool(self._req_known.all())

    def _reset(self, mesh: str, n: int):
        self.mesh, self.n, self.last_seq = mesh, n, -1
        self.paint, self.required = np.zeros(n), np.zeros(n)
        # before its first update the publisher's paint is all zero: known
        self._paint_known, self._req_known = np.ones(n, bool), np.zeros(n, bool)

    @staticmethod
    def check(m) -> str | None:
        """What is wrong with an update, or None."""
        n = m.n_cells
        if n < 0 or m.n_changed != len(m.changed_cell) or m.n_changed != len(m.changed_paint):
            return f"n_changed={m.n_changed} with {len(m.changed_cell)} cells and {len(m.changed_paint)} values"
        if m.n_refresh != len(m.refresh_paint) or m.n_refresh != len(m.refresh_required):
            return f"n_refresh={m.n_refresh} with {len(m.refresh_paint)} paint and {len(m.refresh_required)} required"
        if m.n_refresh > n or (n and not 0 <= m.refresh_first < n) or (not n and m.n_refresh):
            return f"refresh slice {m.refresh_first}+{m.n_refresh} outside {n} cells"
        if m.n_changed and (min(m.changed_cell) < 0 or max(m.changed_cell) >= n):
            return f"changed cell outside 0..{n - 1}"
        if not (math.isfinite(m.quantum) and m.quantum > 0) or m.resend < 1 or m.seq < 0:
            return f"quantum={m.quantum}, resend={m.resend}, seq={m.seq}"
        return None

    def apply(self, m) -> bool:
        """Apply one update; False (and counted in ``bad``) if it is malformed."""
        err = self.check(m)
        if err is not None:
            self.bad += 1
            self.last_error = f"malformed paint_update_t: {err}"
            return False
        self.received += 1
        if m.mesh != self.mesh or m.n_cells != self.n:
            if self.mesh is not None:
                self.restarts += 1
            self._reset(m.mesh, m.n_cells)
        elif m.seq < self.last_seq:           # the publisher started again: its paint is zero again
            self.restarts += 1
            self._reset(m.mesh, m.n_cells)
        elif m.seq == self.last_seq:          # the same update again (e.g. a log replayed twice)
            self.duplicates += 1
            return True
        gap = m.seq - self.last_seq - 1
        if gap > 0:
            self.missed += gap
            if gap < m.resend:
                self.recovered += gap
            else:
                self._paint_known[:] = False
        self.last_seq, self.utime = m.seq, int(m.utime)
        q = float(m.quantum)
        if m.n_refresh:
            idx = (m.refresh_first + np.arange(m.n_refresh)) % self.n
            self.paint[idx] = np.asarray(m.refresh_paint, float) * q
            self.required[idx] = np.asarray(m.refresh_required, float) * q
            self._paint_known[idx] = True
            self._req_known[idx] = True
        if m.n_changed:
            cells = np.asarray(m.changed_cell, np.int64)
            self.paint[cells] = np.asarray(m.changed_paint, float) * q
            self._paint_known[cells] = True
        self.metrics = {k: float(getattr(m, k)) for k in ("coverage", "mse", "overspray", "score")}
        return True

    def view(self):
        """The state as a ``paint_state_t``-shaped object (mesh, n_cells, paint, required, metrics)."""
        return SimpleNamespace(utime=self.utime, mesh=self.mesh or "", n_cells=self.n,
                               paint=self.paint.astype(np.float32), required=self.required.astype(np.float32),
                               complete=self.complete, **self.metrics)

    def counters(self, prefix: str) -> dict:
        return {f"{prefix}_last_seq": self.last_seq, f"{prefix}_missed": self.missed, f"{prefix}_recovered": self.recovered,
                f"{prefix}_restarts": self.restarts, f"{prefix}_bad": self.bad,
                f"{prefix}_incomplete": int(self.n > 0 and not self.complete)}
