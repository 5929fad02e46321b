"""How long a bench will take: said before it starts, refined while it runs.

A bench lists the steps it is about to do, each with its expected wall seconds
computed from that step's work (seconds of a timed run, events to read, solves,
simulated seconds; times a per-unit cost: a fixed pace where the step is
paced by the clock, else a CPU cost measured on this machine that the bench
states, times ``cpu_slowdown()``: what a short busy-loop probe says one process
gets of a core right now).
``start()`` prints, on stderr, the number of steps, the estimate and the time
it should be done; ``done()`` after each step prints the steps done, the time
elapsed and the time left: the remaining steps' expected seconds times what
the finished steps measured against their expectation (so a slow machine's
first step corrects the rest). stdout stays for the JSON lines.

From a shell script (steps as ``label=seconds``; the state lives in a file)::

    python -m hhr.benchtime start STATE NAME "basis" [--quick "make bench-NAME QUICK=1"] step1=12 step2=30
    python -m hhr.benchtime done STATE          # after each step, in order
"""
from __future__ import annotations

import datetime
import json
import math
import sys
import time


def fmt_duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = max(0, int(round(s)))
    if s < 90:
        return f"{s} s"
    if s < 5400:
        return f"{round(s / 60)} min"
    return f"{s / 3600:.1f} h"


def cpu_slowdown(probe_s: float = 0.4) -> tuple[float, str]:
    """How much longer than its CPU time a CPU-bound step takes here now, measured: a
    busy loop of ``probe_s`` wall seconds and the CPU time this thread got in it (a
    share of a core on a loaded machine; at least a whole one). (factor, what it is from).
    The load average was tried first and was off by 3x either way on this 2-core machine
    (it counts other users' waiting threads, not what one process gets)."""
    t0, c0 = time.monotonic(), time.thread_time()
    x = 0
    while time.monotonic() - t0 < probe_s:
        x += 1
    wall, cpu = time.monotonic() - t0, time.thread_time() - c0
    f = max(1.0, wall / cpu) if cpu > 0 else 10.0
    return f, f"CPU time x{f:.1f}: this process got {100 / f:.0f} % of a core in a {probe_s:g} s probe"


class Plan:
    """The steps of a bench run: ``steps`` = [(label, expected wall seconds)]."""

    def __init__(self, bench: str, steps, basis: str, echo=None, t0: float | None = None, quick: str = ""):
        self.bench, self.quick = bench, quick
        self.steps = [(str(label), float(s)) for label, s in steps]
        if not self.steps:
            raise ValueError(f"bench {bench}: nothing to do")
        if any(not math.isfinite(s) or s < 0 for _, s in self.steps):
            raise ValueError(f"bench {bench}: a step's expected seconds must be finite and >= 0")
        self.basis = basis
        self.echo = echo or (lambda m: print(m, file=sys.stderr, flush=True))
        self.n_done = 0
        self.t0 = time.time() if t0 is None else t0

    @property
    def expected_s(self) -> float:
        return sum(s for _, s in self.steps)

    def elapsed_s(self) -> float:
        return time.time() - self.t0

    def remaining_s(self) -> float:
        done_expected = sum(s for _, s in self.steps[:self.n_done])
        left = sum(s for _, s in self.steps[self.n_done:])
        if self.n_done and done_expected > 0:
            return left * self.elapsed_s() / done_expected     # what this run measures
        return left

    def start(self):
        total = self.remaining_s()
        at = datetime.datetime.now(datetime.timezone.utc) + datetime.timedelta(seconds=total)
        self.echo(f"bench {self.bench}: {len(self.steps)} steps, estimate {fmt_duration(total)} ({self.basis}), "
                  f"done about {at:%H:%M} UTC; the time left follows each step"
                  + (f"; a quick variant: {self.quick}" if self.quick else ""))
        return self

    def done(self, note: str = ""):
        """The next step is done."""
        if self.n_done >= len(self.steps):
            return
        label = self.steps[self.n_done][0]
        self.n_done += 1
        if self.n_done == len(self.steps):
            msg = f"bench {self.bench}: all {len(self.steps)} steps done in {fmt_duration(self.elapsed_s())}"
        else:
            msg = (f"bench {self.bench}: {self.n_done}/{len(self.steps)} steps ({label}) done, "
                   f"{fmt_duration(self.elapsed_s())} elapsed, about {fmt_duration(self.remaining_s())} left")
        self.echo(msg + (f"; {note}" if note else ""))

    # the shell interface keeps a plan in a JSON file between calls
    def save(self, path):
        with open(path, "w") as f:
            json.dump({"bench": self.bench, "steps": self.steps, "basis": self.basis, "n_done": self.n_done,
                       "t0": self.t0, "quick": self.quick}, f)

    @classmethod
    def load(cls, path):
        with open(path) as f:
            d = json.load(f)
        p = cls(d["bench"], d["steps"], d["basis"], t0=d["t0"], quick=d.get("quick", ""))
        p.n_done = int(d["n_done"])
        return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    usage = ("usage: python -m hhr.benchtime start STATE NAME BASIS [--quick CMD] LABEL=SECONDS...  |  "
             "python -m hhr.benchtime done STATE [NOTE]")
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__ + "\n" + usage)
        return 0
    try:
        if argv[0] == "start" and len(argv) >= 5:
            steps, quick, rest = [], "", argv[4:]
            if rest[:1] == ["--quick"] and len(rest) >= 2:
                quick, rest = rest[1], rest[2:]
            for w in rest:
                label, sep, s = w.rpartition("=")
                if not sep or not label:
                    raise ValueError(f"step {w!r} is not LABEL=SECONDS")
                steps.append((label, float(s)))
            p = Plan(argv[2], steps, argv[3], quick=quick)
            p.start()
            p.save(argv[1])
            return 0
        if argv[0] == "done" and len(argv) in (2, 3):
            p = Plan.load(argv[1])
            p.done(argv[2] if len(argv) == 3 else "")
            p.save(argv[1])
            return 0
    except (OSError, ValueError, KeyError) as e:
        print(f"benchtime: {e}", file=sys.stderr)
        return 2
    print(usage, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
