"""How long a study run will take, said before it starts and refined while it runs.

The estimate comes from the work about to be done: each remaining trial's
expected simulated seconds (the task's ``duration_s``, the compliance sweep's
length / speed, or for a drawing trial the thesis's mean finish time of its
condition, capped by ``max_trial_s``), turned into wall seconds by the
simulator speed, plus a per-trial overhead (rig start and stop). An unpaced
run (speed 0) runs as fast as the machine allows: then the wall/sim ratio
measured on this study's earlier trials on this machine (their session
records) is used, else an assumed one, and once a trial of this run has
finished, the ratio measured on it.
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


def measured_ratio(root, study: Study) -> float | None:
    """Median wall/sim-second ratio of this study's finished trials stored under root."""
    ratios = []
    for pid, pdir in storage.participants(root, study.id):
        state = storage.read_json(pdir / "session.json", {}) or {}
        plan = {t.index: t for t in study.plan(pid)}
        for key, rec in state.get("trials", {}).items():
            t = plan.get(int(key))
            if t is None or rec.get("status") != "done" or "ended_wall" not in rec or "started_wall" not in rec:
                continue
            sim = expected_sim_s(study, t)
            if sim > 0:
                ratios.append(max(rec["ended_wall"] - rec["started_wall"] - OVERHEAD_S, 0.0) / sim)
    return statistics.median(ratios) if ratios else None


class Progress:
    """The trials a run is about to do; ``start()`` prints the estimate, ``trial_done()`` the time left."""

    def __init__(self, study: Study, todo: list[tuple[int, Trial]], speed: float, root=None, echo=print):
        self.study, self.todo, self.speed, self.echo = study, list(todo), speed, echo
        self.sim_s = {(p, t.index): expected_sim_s(study, t) for p, t in self.todo}
        self.ratio_source = "the simulator's speed"
        if speed and speed > 0:
            self.ratio = 1.0 / speed
        else:
            m = measured_ratio(root, study) if root is not None else None
            self.ratio = m if m is not None else UNPACED_RATIO_GUESS
            self.ratio_source = ("this study's earlier trials on this machine" if m is not None else
                                 f"an assumed x{1 / UNPACED_RATIO_GUESS:g} (unpaced; refined after the first trial)")
        self.done: set = set()
        self.t0 = time.monotonic()
        self.run_sim_s = 0.0

    def remaining_s(self) -> float:
        left = [k for k in self.sim_s if k not in self.done]
        return sum(self.sim_s[k] * self.ratio + OVERHEAD_S for k in left)

    def start(self):
        total = self.remaining_s()
        n_part = len({p for p, _ in self.todo})
        sim = sum(self.sim_s.values())
        eta = datetime.datetime.now(datetime.timezone.utc) + datetime.timedelta(seconds=total)
        self.echo(f"study {self.study.id}: {len(self.todo)} trials to run for {n_part} participants, "
                  f"about {fmt_duration(sim)} of simulated time; estimate {fmt_duration(total)} "
                  f"(from {self.ratio_source}), done about {eta:%H:%M} UTC. Ctrl-C stops; rerunning the same "
                  f"command continues where it stopped.")

    def trial_done(self, participant: int, trial: int, wall_s: float):
        key = (participant, trial)
        if key in self.done or key not in self.sim_s:
            return
        self.done.add(key)
        if not (self.speed and self.speed > 0):
            # unpaced: what this machine does, measured on this run's trials
            self.run_sim_s += self.sim_s[key]
            elapsed_sim_wall = max(time.monotonic() - self.t0 - OVERHEAD_S * len(self.done), 0.0)
            if self.run_sim_s > 0:
                self.ratio = elapsed_sim_wall / self.run_sim_s
        left = self.remaining_s()
        self.echo(f"study {self.study.id}: {len(self.done)}/{len(self.sim_s)} trials done, "
                  f"{fmt_duration(time.monotonic() - self.t0)} elapsed, about {fmt_duration(left)} left")
