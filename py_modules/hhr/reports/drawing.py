"""What a drawing-sim run achieved, from its log alone.

* finish time: first EE_TARGET to the LINE_PROGRESS that completes the last line;
* the lower bound: total line length / drawing speed (the planner's config);
* the pen tip's distance from the task's lines while drawing (TRUTH_TIP while
  the target has the pen down and the tip touches the plane);
* the fraction of JOINT_CMD at the workspace limit (target clamped);
* the ESKF's error against ground truth (STATE_ROBOT vs TRUTH_ROBOT at the
  same utime), after its first second;
* whether the run was honest: the processes that read TRUTH_* without being
  declared readers (hhr.truth, from the RIG_STATUS in the log). A run with any
  (e.g. the planner's oracle tip, ``reach.tip_source = "truth"``) is labelled
  ORACLE in the summary and report.
"""
from __future__ import annotations

import bisect
import dataclasses
import json
from pathlib import Path

import numpy as np

from hhr import msgs
from hhr import rotation as rot
from hhr.truth import label, truth_readers

TOUCH_M = 0.001          # the tip is drawing when within 1 mm of the plane (pen down, lift is 5 mm)
ESKF_SETTLE_S = 1.0      # skip the ESKF's initialisation when scoring it
LINE_SAMPLE_M = 0.0002   # task lines are sampled this finely for distances


@dataclasses.dataclass
class DrawingResult:
    phrase: str
    n_lines: int
    n_completed: int
    finish_s: float | None
    lower_bound_s: float
    ratio: float | None
    tip_err_mean_mm: float | None
    tip_err_max_mm: float | None
    drawing_samples: int
    at_limit_frac: float
    eskf_pos_err_mean_mm: float | None
    eskf_pos_err_max_mm: float | None
    eskf_rot_err_mean_mrad: float | None
    sim_s: float
    truth_readers: dict = dataclasses.field(default_factory=dict)  # process -> TRUTH_* channels it read
    recorded: dict = dataclasses.field(default_factory=dict)   # from the log's manifest: rig, revision, seeds
    tip_plane_xy: list = dataclasses.field(default_factory=list, repr=False)

    def summary(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("tip_plane_xy")
        d["run"] = self.run_label
        return d

    @property
    def run_label(self) -> str:
        """"honest", or "ORACLE: ..." naming who read the truth."""
        return label(self.truth_readers)


def _read(log_path):
    from hhr.lcmlog import LogReader
    wanted = {"EE_TARGET": msgs.ee_target2_t, "LINE_PROGRESS": msgs.line_progress2_t, "TRUTH_TIP": msgs.rigid_body_t,
              "JOINT_CMD": msgs.joint_cmd2_t, "STATE_ROBOT": msgs.state2_t, "TRUTH_ROBOT": msgs.state2_t,
              "RIG_STATUS": msgs.process_status_t}
    out = {k: [] for k in wanted}
    with LogReader(log_path, channels=wanted) as log:
        for _ts, ch, data in log.iter_raw():
            m = msgs.decode(data)   # by fingerprint: an old log's deprecated types (no seq) read the same
            if msgs.current_type(type(m)) is not wanted[ch]:
                raise msgs.DecodeError(f"{ch}: {type(m).__name__}, expected {wanted[ch].__name__}")
            out[ch].append(m)
        out["_problems"] = [str(p) for p in log.problems]
    return out


def analyse(log_path, drawing_config_path, overrides=()) -> DrawingResult:
    from scipy.spatial import cKDTree

    from hhr import REPO_ROOT
    from hhr.drawing.config import load_config
    recorded, drawing_config_path = _recorded_config(log_path, drawing_config_path, REPO_ROOT)
    cfg = load_config(drawing_config_path, overrides)
    task = cfg.build_task(REPO_ROOT)
    plane = task.plane
    lower = task.lower_bound_s(cfg.planner.draw_speed_mps)
    ev = _read(log_path)
    if not ev["EE_TARGET"]:
        raise ValueError(f"{log_path}: no EE_TARGET: the planner never ran")
    t0 = ev["EE_TARGET"][0].utime
    finish = None
    n_done = n_lines = 0
    for m in ev["LINE_PROGRESS"]:
        n_lines, n_done = m.n_lines, max(n_done, m.n_completed)
        if finish is None and m.n_lines and m.n_completed == m.n_lines:
            finish = (m.utime - t0) * 1e-6
    # pen tip vs the lines while drawing
    tgt_t = [m.utime for m in ev["EE_TARGET"]]
    pts = np.concatenate([plane.to_world(l.sample(0, 1, LINE_SAMPLE_M)) for l in task.lines])
    tree = cKDTree(pts)
    drawn, xy = [], []
    for m in ev["TRUTH_TIP"]:
        i = bisect.bisect_right(tgt_t, m.utime) - 1
        if i < 0 or not ev["EE_TARGET"][i].tool_on:
            continue
        p2, h = plane.to_plane(np.asarray(m.pos))
        if abs(h) > TOUCH_M:
            continue
        drawn.append(m.pos)
        xy.append(p2.tolist())
    dist = tree.query(np.asarray(drawn))[0] if drawn else np.zeros(0)
    # workspace limit
    cmds = ev["JOINT_CMD"]
    at_limit = float(np.mean([not c.reachable for c in cmds])) if cmds else 0.0
    # ESKF vs truth
    # (on a simulated rig the estimate's times are the truth's; through the hardware path they are the
    # IMU board's, mapped to bus time: the truth is interpolated to them, over at most one truth period)
    truth = ev["TRUTH_ROBOT"]
    truth_t = [m.utime for m in truth]
    period = (truth_t[-1] - truth_t[0]) / max(1, len(truth_t) - 1) if len(truth_t) > 1 else 0
    first_state = ev["STATE_ROBOT"][0].utime if ev["STATE_ROBOT"] else None
    pe, re = [], []
    for s in ev["STATE_ROBOT"]:
        if (s.utime - first_state) * 1e-6 < ESKF_SETTLE_S or s.status == s.STATUS_INITIALISING:
            continue  # (an initialising filter has no estimate yet: e.g. after an IMU gap on hardware)
        i = bisect.bisect_right(truth_t, s.utime) - 1
        if i < 0:
            continue
        a = truth[i]
        if a.utime == s.utime:
            pos, quat = a.pos, a.quat
        elif i + 1 < len(truth) and truth_t[i + 1] - a.utime <= 1.5 * period:
            b = truth[i + 1]
            u = (s.utime - a.utime) / (b.utime - a.utime)
            pos = np.add(a.pos, u * np.subtract(b.pos, a.pos))
            quat = rot.qslerp(tuple(a.quat), tuple(b.quat), u)
        else:
            continue
        pe.append(np.linalg.norm(np.subtract(s.pos, pos)))
        re.append(rot.angle_between(tuple(s.quat), tuple(quat)))
    sim_s = (ev["TRUTH_ROBOT"][-1].utime - ev["TRUTH_ROBOT"][0].utime) * 1e-6 if ev["TRUTH_ROBOT"] else 0.0
    return DrawingResult(
        phrase=task.name or cfg.task.phrase, n_lines=n_lines or len(task.lines), n_completed=n_done,
        finish_s=finish, lower_bound_s=lower, ratio=finish / lower if finish else None,
        tip_err_mean_mm=float(dist.mean() * 1e3) if len(dist) else None,
        tip_err_max_mm=float(dist.max() * 1e3) if len(dist) else None,
        drawing_samples=len(dist), at_limit_frac=at_limit,
        eskf_pos_err_mean_mm=float(np.mean(pe) * 1e3) if pe else None,
        eskf_pos_err_max_mm=float(np.max(pe) * 1e3) if pe else None,
        eskf_rot_err_mean_mrad=float(np.mean(re) * 1e3) if re else None,
        sim_s=sim_s, truth_readers=truth_readers(ev["RIG_STATUS"]), recorded=recorded, tip_plane_xy=xy)


def _recorded_config(log_path, config_path, repo_root):
    """What the log's manifest says about the run, and the drawing config the run
    actually read: the manifest's copy when it differs from today's file (the
    report scores the task that was drawn), else ``config_path``."""
    import tempfile
    from pathlib import Path
    from hhr.lcmlog import read_manifest
    man = read_manifest(log_path)
    if man is None:
        return {"manifest": False}, config_path
    rec = {"manifest": True, "rig": man.rig, "revision": man.revision, "seeds": man.seeds}
    p = Path(config_path)
    try:
        rel = str(p.resolve().relative_to(Path(repo_root).resolve()))
    except ValueError:
        rel = str(p)
    texts = dict(zip(man.file_path, man.file_text))
    if rel in texts and p.exists() and texts[rel] != p.read_text():
        tmp = Path(tempfile.mkdtemp(prefix="hhr-report-")) / p.name
        tmp.write_text(texts[rel])
        rec["config"] = f"{rel} as recorded in the log (today's file differs)"
        return rec, tmp
    return rec, config_path


def plot(result: DrawingResult, drawing_config_path, out_png, overrides=()):
    """The drawn result (pen-down tip samples) over the task, in plane coordinates."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hhr import REPO_ROOT
    from hhr.drawing.config import load_config
    task = load_config(drawing_config_path, overrides).build_task(REPO_ROOT)
    fig, ax = plt.subplots(figsize=(10, 4), dpi=110)
    for line in task.lines:
        p = line.sample(0, 1, 5e-4) * 1e3
        ax.plot(p[:, 0], p[:, 1], color="0.8", lw=4, solid_capstyle="round", zorder=1)
    if result.tip_plane_xy:
        xy = np.asarray(result.tip_plane_xy) * 1e3
        ax.scatter(xy[:, 0], xy[:, 1], s=0.3, color="tab:blue", zorder=2, label="pen tip, pen down")
    ax.set_aspect("equal")
    ax.set_xlabel("plane x (mm)")
    ax.set_ylabel("plane y (mm)")
    fin = f"{result.finish_s:.1f} s" if result.finish_s else "unfinished"
    err = f"{result.tip_err_mean_mm:.2f} mm mean, {result.tip_err_max_mm:.2f} mm worst" \
        if result.tip_err_mean_mm is not None else "no pen-down samples"
    ax.set_title(f"{'' if not result.truth_readers else 'ORACLE run: '}{result.phrase}: {result.n_completed}/{result.n_lines} lines, {fin} "
                 f"(bound {result.lower_bound_s:.1f} s); tip off the line {err}", fontsize=9)
    ax.legend(loc="upper right", fontsize=8, markerscale=10)
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)


def write_report(result: DrawingResult, drawing_config_path, run_dir: Path, overrides=()) -> Path:
    png = run_dir / "drawing.png"
    plot(result, drawing_config_path, png, overrides)
    (run_dir / "report.json").write_text(json.dumps(result.summary(), indent=1))
    return png


def format_summary(r: DrawingResult) -> str:
    def f(v, fmt, unit=""):
        return "-" if v is None else format(v, fmt) + unit
    return "\n".join([
        f"run             {r.run_label}",
        f"task            {r.phrase}: {r.n_completed}/{r.n_lines} lines",
        f"finish time     {f(r.finish_s, '.1f', ' s')}   lower bound {r.lower_bound_s:.1f} s   ratio {f(r.ratio, '.3f')}",
        f"pen tip         {f(r.tip_err_mean_mm, '.2f', ' mm')} mean, {f(r.tip_err_max_mm, '.2f', ' mm')} worst from the line "
        f"({r.drawing_samples} pen-down samples)",
        f"workspace limit {100 * r.at_limit_frac:.1f} % of joint commands clamped",
        f"ESKF vs truth   {f(r.eskf_pos_err_mean_mm, '.2f', ' mm')} mean, {f(r.eskf_pos_err_max_mm, '.2f', ' mm')} worst; "
        f"{f(r.eskf_rot_err_mean_mrad, '.2f', ' mrad')} mean",
    ])
