"""How long a study run will take, said before it starts and refined while it runs.

The estimate comes from the work about to be done. Each remaining trial has an
expected length in simulated seconds: the task's ``duration_s``, the
compliance sweep's length / speed, or for a drawing trial the lower bound of
the phrase the planner will draw (its total line length / drawing speed, from
the trial's own planner options) times how much longer than that a simulated
person takes. Simulated seconds become wall seconds at a wall-per-sim ratio
(1 / speed when paced; unpaced: what this machine achieves), plus a per-trial
overhead (rig start and stop).

Both factors are measured where they can be: on this study's finished trials
stored here (their session records hold the bus time each trial spanned and
the wall time it took: the finish / lower bound ratio and the simulator speed
actually achieved), and during the run on its own finished trials. Only
without any measurement are they assumed (``FINISH_RATIO_GUESS``,
``UNPACED_RATIO_GUESS``), and the start line says so.
"""
from __future__ import annotations

import argparse
import datetime
import functools
import shlex
import statistics
import time

from hhr.studies import storage
from hhr.studies.design import Study, Trial
from hhr.benchtime import fmt_duration

OVERHEAD_S = 6.0            # per trial: rig start (logger, then world), settle, stop
UNPACED_RATIO_GUESS = 0.5   # wall s per sim s when unpaced and nothing measured yet (~x2 on a 2-core machine)
# finish time / lower bound of a simulated drawing trial when none is stored yet: one
# simulated participant of drawing-control (studies README) drew in 160-184 s of bus
# time against lower bounds of 137-162 s
FINISH_RATIO_GUESS = 1.15


def _trial_env_value(study: Study, trial: Trial, key: str) -> str:
    """The value of env ``key`` a trial's rig gets from its levels and task (joined
    where ``[rig].append_env`` says so, as the session does)."""
    parts = [study.level_env.get((f, lv), {}) for f, lv in trial.condition.levels] + [trial.task.env]
    out = None
    for part in parts:
        if key in part:
            out = f"{out} {part[key]}" if (out is not None and key in study.append_env) else part[key]
    return out or ""


@functools.lru_cache(maxsize=64)
def _planner_lower_bound_s(rig: str, command: str, extra: str) -> float | None:
    """The lower bound (total line length / drawing speed) of the task that rig
    command ``command`` (hhr-drawing-planner) draws with options ``extra`` appended."""
    from hhr import REPO_ROOT
    from hhr.drawing.config import load_config
    from hhr.rig import load
    cmd = next((c for c in load(REPO_ROOT / rig).commands if c.id == command), None)
    if cmd is None:
        return None
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--config", default="config/drawing.toml")
    ap.add_argument("--set", action="append", default=[])
    a, _ = ap.parse_known_args(shlex.split(cmd.exec) + shlex.split(extra))
    cfg = load_config(REPO_ROOT / a.config, a.set)
    return cfg.build_task(REPO_ROOT).lower_bound_s(cfg.planner.draw_speed_mps)


def drawing_lower_bound_s(study: Study, trial: Trial) -> float | None:
    """A drawing trial's lower bound in simulated seconds, from the planner options it runs with."""
    command = study.until_exit or next(iter(study.args_env), "planner")
    key = study.args_env.get(command)
    try:
        return _planner_lower_bound_s(study.rig, command, _trial_env_value(study, trial, key) if key else "")
    except Exception:
        return None


def work_sim_s(study: Study, trial: Trial) -> float:
    """The trial's work in simulated seconds before the finish ratio: a fixed
    duration, the sweep, or (drawing) the phrase's lower bound."""
    from hhr.studies.kinds import kind_of
    p = trial.task.params
    if "duration_s" in p:
        return float(p["duration_s"])
    if study.kind == "drawing":
        lb = drawing_lower_bound_s(study, trial)
        return lb if lb is not None else study.max_trial_s
    try:
        _, env = kind_of(study).setup(study, trial, 1.0, None)
        return float(env.get("HHR_SIM_DURATION", study.max_trial_s))
    except Exception:
        return study.max_trial_s


def _open_ended(study: Study, trial: Trial) -> bool:
    """A trial that ends when the task is done (drawing), not after a fixed time."""
    return study.kind == "drawing" and "duration_s" not in trial.task.params


def expected_sim_s(study: Study, trial: Trial, finish_ratio: float = FINISH_RATIO_GUESS) -> float:
    """Expected simulated seconds of a trial; an open-ended (drawing) trial's work
    times ``finish_ratio``, capped by ``max_trial_s``."""
    w = work_sim_s(study, trial)
    return min(w * finish_ratio, study.max_trial_s) if _open_ended(study, trial) else w


def expected_wall_s(sim_s: float, speed: float) -> float:
    """Wall seconds of a trial of ``sim_s`` simulated seconds before any measurement:
    at 1 / speed (unpaced: the assumed ratio), plus the overhead."""
    ratio = 1.0 / speed if speed and speed > 0 else UNPACED_RATIO_GUESS
    return sim_s * ratio + OVERHEAD_S


def calibration(root, study: Study, speed: float) -> dict:
    """What this study's finished trials stored under ``root`` measured on this
    machine: for open-ended (drawing) trials the median finish / lower bound
    (``finish_ratio``, from the bus time each trial spanned); then, with that ratio,
    the median measured / expected wall time (``scale``: the per-trial cost here,
    overhead included, against the model) and the simulator speed achieved (``speed``,
    sim seconds per wall second over whole trials); ``n`` trials measured."""
    recs = []
    for pid, pdir in storage.participants(root, study.id):
        state = storage.read_json(pdir / "session.json", {}) or {}
        plan = {t.index: t for t in study.plan(pid)}
        for key, rec in state.get("trials", {}).items():
            t = plan.get(int(key))
            if t is None or rec.get("status") != "done":
                continue
            try:
                wall_s = float(rec["ended_wall"]) - float(rec["started_wall"])
                sim_s = (int(rec["stop_utime"]) - int(rec["start_utime"])) * 1e-6
            except (KeyError, TypeError, ValueError):
                continue
            if wall_s > 0:
                recs.append((t, wall_s, sim_s))
    ratios = [s / work_sim_s(study, t) for t, _, s in recs if _open_ended(study, t) and s > 0]
    ratio = statistics.median(ratios) if ratios else None
    r = ratio if ratio is not None else FINISH_RATIO_GUESS
    scales = [w / expected_wall_s(expected_sim_s(study, t, r), speed) for t, w, _ in recs]
    speeds = [s / w for _, w, s in recs if s > 0]
    return {"finish_ratio": ratio, "scale": statistics.median(scales) if scales else None,
            "speed": statistics.median(speeds) if speeds else None, "n": len(recs)}


class Progress:
    """The trials a run is about to do; ``start()`` prints the estimate, ``trial_done()`` the time left.

    Each trial's expected wall time = its expected simulated seconds x wall per
    sim second + a per-trial overhead, with both factors measured on this study's
    stored trials where there are any (``calibration``); after each trial of this
    run, the ratio of what its trials took to what was expected corrects the rest."""

    def __init__(self, study: Study, todo: list[tuple[int, Trial]], speed: float, root=None, echo=print):
        self.study, self.todo, self.speed, self.echo = study, list(todo), speed, echo
        cal = calibration(root, study, speed) if root is not None else {"finish_ratio": None, "scale": None,
                                                                          "speed": None, "n": 0}
        self.calibration = cal
        ratio = cal["finish_ratio"] if cal["finish_ratio"] is not None else FINISH_RATIO_GUESS
        self.sim_s = {(p, t.index): expected_sim_s(study, t, ratio) for p, t in self.todo}
        self.expected = {k: expected_wall_s(v, speed) for k, v in self.sim_s.items()}
        self.scale = cal["scale"] if cal["scale"] is not None else 1.0
        measured = cal["scale"] is not None
        parts = [f"x{speed:g}" if speed and speed > 0 else
                 "unpaced" + ("" if measured else f", assumed x{1 / UNPACED_RATIO_GUESS:g} of real time")]
        if any(_open_ended(study, t) for _, t in self.todo):
            parts.append(f"each drawing {ratio:.2f} x its phrase's lower bound "
                         f"({'measured' if cal['finish_ratio'] is not None else 'assumed'})")
        parts.append(f"{OVERHEAD_S:g} s per trial to start and stop the rig")
        if measured:
            parts.append(f"x{cal['scale']:.2f} the time at x{1 / UNPACED_RATIO_GUESS if not speed else speed:g} "
                         f"as measured on {cal['n']} earlier trials of this study here"
                         + (f" (they ran at x{cal['speed']:.2f} of real time)" if cal["speed"] else ""))
        self.basis = ", ".join(parts) + ("" if cal["n"] else "; refined after the first trial")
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
