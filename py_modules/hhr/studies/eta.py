"""How long a study run will take, said before it starts and refined while it runs.

The estimate comes from the work about to be done: each remaining trial's
expected simulated seconds (the task's ``duration_s``, the compliance sweep's
length / speed, or for a drawing trial the thesis's mean finish time of its
condition, capped by ``max_trial_s``), turned into wall seconds by the
simulator speed, plus a per-trial overhead (rig start and stop). An unpaced
run (speed 0) runs as fast as the machine allows: then the wall/sim ratio
is assumed (x2); a scale factor measured on this study's earlier trials on
this machine (their session records), and once a trial of this run has
finished on this run, corrects the estimate.
"""
from __future__ import annotations

import datetime
import math
import statistics
import time

from hhr.studies import storage
from hhr.studies.design import Study, Trial, matches

OVERHEAD_S = 6.0            # per trial: rig start (logger, then world), settle, stop
UNPACED_RATIO_GUESS = 0.5   # wall s per sim s when unpaced and nothing measured yet (~x2 on a 2-core machine)


def expected_sim_s(study: Study, trial: Trial) -> float:
    from hhr.studies.kinds import kind_of
    p = trial.task.params
    if "duration_s" in p:
        return float(p["duration_s"])
    if study.kind == "drawing":
        for sel, v in ((study.thesis.get("mean") or {}).get("finish_time_s") or {}).items():
            if matches(trial.condition.label, sel):
                return min(float(v), study.max_trial_s)
        return study.max_trial_s
    try:
        _, env = kind_of(study).setup(study, trial, 1.0, None)
        return float(env.get("HHR_SIM_DURATION", study.max_trial_s))
    except Exception:
        return study.max_trial_s


def fmt_duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = max(0, int(round(s)))
    if s < 90:
        return f"{s} s"
    if s < 5400:
        return f"{round(s / 60)} min"
    return f"{s / 3600:.1f} h"


def expected_wall_s(sim_s: float, speed: float) -> float:
    """Wall seconds of a trial of ``sim_s`` simulated seconds before any measurement."""
    ratio = 1.0 / speed if speed and speed > 0 else UNPACED_RATIO_GUESS
    return sim_s * ratio + OVERHEAD_S


def measured_scale(root, study: Study, speed: float) -> float | None:
    """Median of measured / expected wall time over this study's finished trials
    stored under root (their session records): how this machine compares."""
    scales = []
    for pid, pdir in storage.participants(root, study.id):
        state = storage.read_json(pdir / "session.json", {}) or {}
        plan = {t.index: t for t in study.plan(pid)}
        for key, rec in state.get("trials", {}).items():
            t = plan.get(int(key))
            if t is None or rec.get("status") != "done" or "ended_wall" not in rec or "started_wall" not in rec:
                continue
            scales.append((rec["ended_wall"] - rec["started_wall"]) / expected_wall_s(expected_sim_s(study, t), speed))
    return statistics.median(scales) if scales else None


class Progress:
    """The trials a run is about to do; ``start()`` prints the estimate, ``trial_done()`` the time left.

    Each trial's expected wall time is its simulated seconds / speed (unpaced:
    an assumed x2) + a per-trial overhead; a scale factor measured on this
    study's stored trials (and then on this run's) corrects it for the machine."""

    def __init__(self, study: Study, todo: list[tuple[int, Trial]], speed: float, root=None, echo=print):
        self.study, self.todo, self.speed, self.echo = study, list(todo), speed, echo
        self.sim_s = {(p, t.index): expected_sim_s(study, t) for p, t in self.todo}
        self.expected = {k: expected_wall_s(v, speed) for k, v in self.sim_s.items()}
        m = measured_scale(root, study, speed) if root is not None else None
        self.scale = m if m is not None else 1.0
        pace = f"x{speed:g}" if speed and speed > 0 else f"unpaced, assumed x{1 / UNPACED_RATIO_GUESS:g}"
        self.basis = (f"{pace}, {OVERHEAD_S:g} s per trial to start and stop the rig"
                      + (f", scaled x{m:.2f} as measured on this study's earlier trials here" if m is not None
                         else "; refined after the first trial"))
        self.done: set = set()
        self.done_wall = 0.0
        self.t0 = time.monotonic()

    def remaining_s(self) -> float:
        return self.scale * sum(v for k, v in self.expected.items() if k not in self.done)

    def start(self):
        total = self.remaining_s()
        n_part = len({p for p, _ in self.todo})
        sim = sum(self.sim_s.values())
        eta = datetime.datetime.now(datetime.timezone.utc) + datetime.timedelta(seconds=total)
        self.echo(f"study {self.study.id}: {len(self.todo)} trials to run for {n_part} participants, "
                  f"about {fmt_duration(sim)} of simulated time; estimate {fmt_duration(total)} "
                  f"({self.basis}), done about {eta:%H:%M} UTC. Ctrl-C stops; rerunning the same "
                  f"command continues where it stopped.")

    def trial_done(self, participant: int, trial: int, wall_s: float):
        key = (participant, trial)
        if key in self.done or key not in self.sim_s:
            return
        self.done.add(key)
        self.done_wall += max(wall_s, 0.0)
        done_expected = sum(self.expected[k] for k in self.done)
        if done_expected > 0 and self.done_wall > 0:
            self.scale = self.done_wall / done_expected   # what this run measures
        left = self.remaining_s()
        self.echo(f"study {self.study.id}: {len(self.done)}/{len(self.sim_s)} trials done, "
                  f"{fmt_duration(time.monotonic() - self.t0)} elapsed, about {fmt_duration(left)} left")
