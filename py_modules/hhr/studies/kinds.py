"""What is specific to each kind of study: how a trial sets up the simulated
world, which channels its analysis reads, and the metrics of one trial.

Everything else (running trials, storing answers, statistics, the report) is
generic. A kind's ``analyse(study, task, seg)`` gets the trial's segment of the
log (``seg[channel]`` = list of (utime, message) between its START and STOP)
and returns a dict of metrics.
"""
from __future__ import annotations

import math

import numpy as np

from hhr.studies import metrics as m
from hhr.studies.design import Study, Task, Trial


class AnalysisError(ValueError):
    """A trial whose log cannot give its metrics (says which trial and why)."""


def _attitude_rpy(axis) -> list[float]:
    """Roll, pitch, yaw that point the body x axis along ``axis`` (roll 0)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    return [0.0, float(-math.asin(max(-1.0, min(1.0, a[2])))), float(math.atan2(a[1], a[0]))]


class Compliance:
    """Ch. 5: a sweep along a requested line at a requested speed and orientation."""
    metrics = ("abs_position_mm", "rel_position_mm", "trajectory_speed_mm_s", "instant_speed_mm_s",
               "abs_orientation_rad", "rel_orientation_rad")
    units = {"abs_position_mm": "mm", "rel_position_mm": "mm", "trajectory_speed_mm_s": "mm/s",
             "instant_speed_mm_s": "mm/s", "abs_orientation_rad": "rad", "rel_orientation_rad": "rad"}
    titles = {"abs_position_mm": "Abs. Position", "rel_position_mm": "Rel. Position",
              "trajectory_speed_mm_s": "Trajectory Speed", "instant_speed_mm_s": "Instant Speed",
              "abs_orientation_rad": "Abs. Orientation", "rel_orientation_rad": "Rel. Orientation"}

    @staticmethod
    def check_task(task: Task):
        p = task.params
        for k in ("line_from", "line_to", "speed_mps", "tool_axis"):
            if k not in p:
                raise ValueError(f"task {task.id}: compliance tasks need {k}")
        if not p["speed_mps"] > 0:
            raise ValueError(f"task {task.id}: speed_mps must be > 0")

    @staticmethod
    def setup(study: Study, trial: Trial, speed_factor: float = 1.0, model=None) -> tuple[dict, dict]:
        """(sim overrides, env) that make the simulated hand sweep the task's line."""
        task = trial.task
        Compliance.check_task(task)
        p = task.params
        sim = study.simulation
        lead_in, lead_out = float(sim.get("lead_in_s", 0.5)), float(sim.get("lead_out_s", 0.5))
        a, b = [float(x) for x in p["line_from"]], [float(x) for x in p["line_to"]]
        sweep_s = math.dist(a, b) / (float(p["speed_mps"]) * speed_factor)
        t1, t2 = lead_in, lead_in + sweep_s
        over = {
            "hand.path": "waypoints",
            "hand.waypoints": [[0.0, *a], [t1, *a], [t2, *b], [t2 + lead_out, *b]],
            "hand.attitude_rpy": _attitude_rpy(p["tool_axis"]),
            "hand.centre": a,
        }
        # hhr-sim's hand follows the waypoints on its own path clock, which its
        # speed variation slows or speeds: give a slow person half as long again
        # to finish (they then hold at the end, which the pass window ignores)
        return over, {"HHR_SIM_DURATION": f"{lead_in + 1.5 * sweep_s + lead_out + 0.2:.3f}"}

    @staticmethod
    def channels(study: Study) -> tuple[str, ...]:
        return (study.analysis.get("pose_channel", "MOCAP_ROBOT"),)

    @staticmethod
    def analyse(study: Study, task: Task, seg: dict) -> dict:
        ch = study.analysis.get("pose_channel", "MOCAP_ROBOT")
        msgs = [(u, x) for u, x in seg.get(ch, []) if getattr(x, "tracked", True)]
        if len(msgs) < 3:
            raise AnalysisError(f"{len(msgs)} tracked {ch} samples in the trial")
        t = np.array([x.utime for _, x in msgs], float) * 1e-6
        order = np.argsort(t, kind="stable")
        t = t[order]
        keep = np.r_[True, np.diff(t) > 0]
        pos = np.array([x.pos for _, x in msgs], float)[order][keep]
        quat = np.array([x.quat for _, x in msgs], float)[order][keep]
        p = task.params
        try:
            return m.compliance_metrics(
                t[keep], pos, quat, p["line_from"], p["line_to"], float(p["speed_mps"]), p["tool_axis"],
                tool_axis_body=study.analysis.get("tool_axis_body", (1.0, 0.0, 0.0)),
                window_s=float(study.analysis.get("speed_window_s", 0.1)),
                min_speed_mps=float(study.analysis.get("min_speed_mps", 0.05)))
        except ValueError as e:
            raise AnalysisError(str(e)) from None


class Spray:
    """Ch. 7: spraying a target pattern; metrics from the scorer's TRUTH_PAINT_STATE
    (analysis.paint_channel: the paint model on the truth, not the planner's)."""
    metrics = ("mse", "completion_s", "coverage", "overspray", "final_score")
    units = {"mse": "", "completion_s": "s", "coverage": "", "overspray": "", "final_score": ""}
    titles = {"mse": "MSE per cell (target bounding box)", "completion_s": "Completion time 10-90 %",
              "coverage": "Coverage", "overspray": "Overspray", "final_score": "Final score"}

    @staticmethod
    def setup(study: Study, trial: Trial, speed_factor: float = 1.0, model=None) -> tuple[dict, dict]:
        """The trial's length, and in a manual-mode trial (the condition's env says
        HHR_SPRAY_MODE=manual) the simulated person's trigger presses over the
        task's pattern (spray_person.py) along the world's raster, which a
        person's speed misjudgement (speed_factor) stretches or shortens."""
        env = {}
        duration = float(trial.task.params.get("duration_s", study.max_trial_s))
        if "duration_s" in trial.task.params:
            env["HHR_SIM_DURATION"] = str(duration)
        over = {}
        world = _base_world(study)
        wps = world.get("hand", {}).get("waypoints")
        if wps and speed_factor != 1.0:
            wps = [[w[0] / speed_factor, *w[1:]] for w in wps]
            over["hand.waypoints"] = wps
        cond_env = {}
        for f, lv in trial.condition.levels:
            cond_env.update(study.level_env.get((f, lv), {}))
        cond_env.update(trial.task.env)
        if cond_env.get("HHR_SPRAY_MODE") == "manual":
            pattern = cond_env.get("HHR_SPRAY_PATTERN")
            if not wps or not pattern:
                raise ValueError(f"study {study.id}: a manual spray trial needs the world's hand.waypoints "
                                 f"([rig].sim_config) and the task's HHR_SPRAY_PATTERN")
            from hhr.studies import spray_person
            from hhr.studies.participants import trial_seed
            sim = study.simulation
            rng = np.random.default_rng(trial_seed(study.id, model.index if model else -1, trial.index, "trigger"))
            over["robot.trigger"] = spray_person.manual_trigger(
                wps, _pattern_target(pattern), duration, rng,
                passes=int(sim.get("manual_passes", 3)), delay_s=float(sim.get("trigger_delay_s", 0.12)),
                sd_s=float(sim.get("trigger_sd_s", 0.08)), skill=model.skill if model else 1.0)
        return over, env

    @staticmethod
    def channels(study: Study) -> tuple[str, ...]:
        return (study.analysis.get("paint_channel", "TRUTH_PAINT_STATE"),)

    @staticmethod
    def final_paint(msgs: list, ch: str):
        """The last message and the paint and required density at its time: a
        paint_update_t stream rebuilt as the viewer and planner rebuild it
        (hhr.paint_wire), or an old log's whole paint_state_t."""
        last = msgs[-1]
        if hasattr(last, "paint"):
            return last, np.asarray(last.paint, float), np.asarray(last.required, float)
        from hhr.paint_wire import PaintMirror
        mirror = PaintMirror()
        for x in msgs:
            mirror.apply(x)
        if not mirror.complete:
            raise AnalysisError(f"{ch}: the paint of the trial's end cannot be rebuilt ({mirror.missed} updates "
                                f"missed, {mirror.bad} malformed, refresh incomplete)")
        return last, mirror.paint.copy(), mirror.required.copy()

    @staticmethod
    def analyse(study: Study, task: Task, seg: dict) -> dict:
        ch = study.analysis.get("paint_channel", "TRUTH_PAINT_STATE")
        msgs = [x for _, x in seg.get(ch, [])]
        if len(msgs) < 2:
            raise AnalysisError(f"{len(msgs)} {ch} messages in the trial")
        t = np.array([x.utime for x in msgs], float) * 1e-6
        keep = np.r_[True, np.diff(t) > 0]
        score = np.array([x.score for x in msgs], float)[keep]
        last, paint, required = Spray.final_paint(msgs, ch)
        cells = study.analysis.get("cells_file")
        if cells:
            # cell centroids (N, 3) of the target mesh, in the paint model's cell order
            centroids = np.loadtxt(cells, delimiter=",", ndmin=2)
            if len(centroids) != len(paint):
                raise AnalysisError(f"{cells}: {len(centroids)} cells, the log's {ch} has {len(paint)}")
            mse = m.cell_mse(paint, required, m.bbox_mask(centroids, required))
        else:
            # no geometry here: the paint model's own bounding-box MSE (same definition)
            mse = float(last.mse)
        lo = float(study.analysis.get("completion_from", 0.1))
        hi = float(study.analysis.get("completion_to", 0.9))
        return {"mse": mse, "mse_all_cells": m.cell_mse(paint, required),
                "completion_s": m.completion_time(t[keep], score, lo, hi),
                "coverage": float(last.coverage), "overspray": float(last.overspray),
                "final_score": float(last.score), "cells": int(last.n_cells)}


class Drawing:
    """Ch. 8: drawing a phrase; finish time from LINE_PROGRESS. The trial ends
    when LINE_PROGRESS says every line is done (the runner stops it then)."""
    metrics = ("finish_time_s", "lines_completed")
    units = {"finish_time_s": "s", "lines_completed": ""}
    titles = {"finish_time_s": "Finish time", "lines_completed": "Lines completed"}

    @staticmethod
    def setup(study: Study, trial: Trial, speed_factor: float = 1.0, model=None) -> tuple[dict, dict]:
        # the simulated person gives up after duration_s (default: the study's max_trial_s)
        return {}, {"HHR_SIM_DURATION": str(float(trial.task.params.get("duration_s", study.max_trial_s)))}

    @staticmethod
    def channels(study: Study) -> tuple[str, ...]:
        return (study.analysis.get("progress_channel", "LINE_PROGRESS"),)

    done_type = "line_progress2_t"

    @staticmethod
    def done_channel(study: Study) -> str:
        """The trial ends (STOP) when a message on this channel says the task is done."""
        return study.analysis.get("progress_channel", "LINE_PROGRESS")

    @staticmethod
    def is_done(msg) -> bool:
        return msg.n_lines > 0 and msg.n_completed >= msg.n_lines

    @staticmethod
    def analyse(study: Study, task: Task, seg: dict) -> dict:
        ch = study.analysis.get("progress_channel", "LINE_PROGRESS")
        msgs = [x for _, x in seg.get(ch, [])]
        if not msgs:
            raise AnalysisError(f"no {ch} messages in the trial")
        start = seg["_start_utime"] * 1e-6
        n_lines = task.params.get("n_lines") or (msgs[-1].n_lines if msgs[-1].n_lines > 0 else None)
        ft = m.finish_time(start, [x.utime * 1e-6 for x in msgs], [x.line_id for x in msgs],
                           [x.completed for x in msgs], n_lines)
        done = len({x.line_id for x in msgs if x.completed})
        return {"finish_time_s": ft, "lines_completed": float(done)}


_TARGETS: dict = {}


def _pattern_target(pattern: str):
    """The spray rig's target for a pattern (loaded once per process: a torso is 24 k cells)."""
    if pattern not in _TARGETS:
        from hhr.spray.common import pattern_target
        _TARGETS[pattern] = pattern_target(pattern)
    return _TARGETS[pattern]


def _base_world(study: Study) -> dict:
    import tomllib

    from hhr import REPO_ROOT
    if not study.sim_config:
        return {}
    p = REPO_ROOT / study.sim_config
    return tomllib.loads(p.read_text()) if p.exists() else {}


KINDS = {"compliance": Compliance, "spray": Spray, "drawing": Drawing}


def kind_of(study: Study):
    return KINDS[study.kind]
