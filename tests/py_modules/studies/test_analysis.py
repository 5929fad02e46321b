"""Analysis and report from synthesised logs in the rig's format (lcm logs with
TRIAL events), for all three kinds: the spray and drawing studies' analysis
works before their rigs exist, and each number in the report can be checked."""
from __future__ import annotations

import json

import lcm
import numpy as np
import pytest

from hhr import msgs
from hhr.studies import analysis, design, questionnaires as q, report, session, storage

T0 = 1_000_000_000


def trial_event(study, pid, trial, cond, task, event, utime):
    m = msgs.trial_event2_t()
    m.utime, m.study, m.participant, m.trial, m.condition, m.task, m.event, m.detail = \
        utime, study, pid, trial, cond, task, event, ""
    return m


def write_log(path, events):
    """events: [(channel, msg)] written with the message utime as log time."""
    path.parent.mkdir(parents=True, exist_ok=True)
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for ch, m in sorted(events, key=lambda e: e[1].utime):
        log.write_event(m.utime, ch, m.encode())
    log.close()


def store(root, st, pid, plan_msgs, answers=None, survey=None):
    """A participant folder as the runner leaves it."""
    pdir = storage.participant_dir(root, st.id, pid)
    state = {"trials": {}, "survey": "done" if survey else "none"}
    for trial, events in plan_msgs:
        tdir = storage.trial_dir(pdir, trial.index)
        E = msgs.trial_event2_t
        t1 = max(m.utime for _, m in events)
        evs = events + [("TRIAL", trial_event(st.id, pid, trial.index, trial.condition.label, trial.task.id,
                                              E.EVENT_START, T0)),
                        ("TRIAL", trial_event(st.id, pid, trial.index, trial.condition.label, trial.task.id,
                                              E.EVENT_STOP, t1))]
        write_log(tdir / "bus.lcmlog", evs)
        state["trials"][str(trial.index)] = {"status": "done", "dir": tdir.name, "condition": trial.condition.label,
                                             "task": trial.task.id, "block": trial.block}
        if answers and trial.index in answers:
            storage.write_json(tdir / "answers.json", {"tlx": answers[trial.index]})
    storage.write_json(pdir / "session.json", state)
    if survey:
        storage.write_json(pdir / "survey.json", survey)


def sweep(offset_z, speed, line=((0.5, -0.3, 1.0), (0.5, 0.3, 1.0))):
    a, b = np.array(line[0]), np.array(line[1])
    n = int(np.linalg.norm(b - a) / speed * 100) + 1
    out = []
    for k in range(n + 20):
        u = min(k / (n - 1), 1.0)
        m = msgs.rigid_body_t()
        m.utime = m.utime_recv = T0 + k * 10_000
        m.body, m.tracked, m.frame, m.residual_m = "ROBOT", True, k, 0.0
        m.pos = list(a + u * (b - a) + [0, 0, offset_z])
        m.quat = [1.0, 0.0, 0.0, 0.0]
        out.append(("MOCAP_ROBOT", m))
    return out


def test_compliance_from_logs(tmp_path, repo):
    st = session.restrict(design.load(repo / "config/studies/compliance.toml"), ["t1"], 4)
    for pid in range(4):
        # detailed: 20 mm off the line, basic: 40 mm; the pass at 0.25 m/s
        store(tmp_path, st, pid, [(t, sweep(0.02 if t.condition.level("vis") == "detailed" else 0.04 + 0.001 * pid,
                                             0.25)) for t in st.plan(pid)])
    sd = analysis.collect(st, tmp_path, progress=False)
    assert sd.problems == [] and len(sd.trials) == 8
    for r in sd.trials:
        want = 20.0 if r["condition"] == "vis=detailed" else 40.0 + r["participant"]
        assert r["abs_position_mm"] == pytest.approx(want, rel=1e-6)
        assert r["trajectory_speed_mm_s"] == pytest.approx(50.0, rel=0.02)
    tests = {t["metric"]: t for t in analysis.test_hypotheses(sd)}
    t = tests["abs_position_mm"]
    assert t["test"] == "ttest_rel" and t["n_a"] == 4 and t["mean_a"] == pytest.approx(20.0)
    assert t["p"] < 0.001                                                  # detailed is lower, one-sided
    path = report.build(st, tmp_path, progress=False)
    html = path.read_text()
    assert "Abs. Position" in html and "20" in html
    data = json.loads((path.parent / "data.json").read_text())
    assert len(data["trials"]) == 8


def test_a_trial_without_events_is_reported_not_fatal(tmp_path, repo):
    st = session.restrict(design.load(repo / "config/studies/compliance.toml"), ["t1"], 2)
    store(tmp_path, st, 0, [(t, sweep(0.02, 0.3)) for t in st.plan(0)])
    # participant 1's first log has no TRIAL events at all
    store(tmp_path, st, 1, [(t, sweep(0.02, 0.3)) for t in st.plan(1)])
    write_log(tmp_path / "compliance/p01/t00/bus.lcmlog", sweep(0.02, 0.3))
    sd = analysis.collect(st, tmp_path, progress=False)
    assert len(sd.trials) == 3
    assert sd.problems == ["p01 trial 0: the log has no TRIAL START/STOP for participant 1 trial 0"]


def paint(utime, score, mse, n=6):
    m = msgs.paint_state_t()
    m.utime, m.mesh, m.n_cells = utime, "target", n
    m.paint, m.required = [0.5] * n, [1.0] * (n // 2) + [0.0] * (n - n // 2)
    m.coverage, m.mse, m.overspray, m.score = 0.5, mse, 0.1, score
    return m


def test_spray_from_logs_with_tlx_per_block(tmp_path, repo):
    st = session.restrict(design.load(repo / "config/studies/spray-assistance.toml"), None, 6)
    mse_of = {"manual": 3e-5, "semi": 2e-5, "auto": 1e-5}
    rng = np.random.default_rng(1)
    for pid in range(6):
        plan = st.plan(pid)
        items, answers = [], {}
        for t in plan:
            mode = t.condition.level("mode")
            # score ramps 0 -> 100 between 10 s and 50 + pid s: 10 %..90 % takes 0.8 * (40 + pid) s
            evs = [("TRUTH_PAINT_STATE", paint(T0 + int(s * 1e6), float(np.clip((s - 10) * 100 / (40 + pid), 0, 100)),
                                         mse_of[mode] * (1 + 0.1 * rng.standard_normal())))
                   for s in np.arange(0, 60.5, 0.5)]
            items.append((t, evs))
            if t.questionnaire:
                level = {"manual": 70, "semi": 55, "auto": 45}[mode] + int(rng.integers(-3, 4))
                answers[t.index] = {"ratings": {s: level for s in q.SCALES},
                                    "comparisons": {f"{a}/{b}": a for a, b in q.PAIRS}}
        store(tmp_path, st, pid, items, answers)
    sd = analysis.collect(st, tmp_path, progress=False)
    assert len(sd.trials) == 54 and len(sd.questionnaires) == 18          # TLX once per mode block
    for r in sd.trials:
        assert r["completion_s"] == pytest.approx(0.8 * (40 + r["participant"]))
        assert r["mse_all_cells"] == pytest.approx((3 * 0.25 + 3 * 0.25) / 6)   # from the per-cell arrays
    tests = analysis.test_hypotheses(sd)
    mse_tests = [t for t in tests if t["metric"] == "mse"]
    assert len(mse_tests) == 6 and {t["task"] for t in mse_tests} == {"round0", "round1", "round2"}
    assert all(t["p"] < 0.01 and t["df"] == 10 for t in mse_tests)       # 6 + 6 - 2, per round
    tlx = [t for t in tests if t["metric"] == "tlx_weighted"]
    assert all(t["p"] < 0.01 for t in tlx)
    path = report.build(st, tmp_path, progress=False)
    names = {p.name for p in path.parent.glob("*.png")}
    assert {"mse.png", "completion_s.png", "tlx_weighted.png", "tlx_factors.png"} <= names


def progress(utime, line, done, n):
    m = msgs.line_progress2_t()
    m.utime, m.line_id, m.start_completion, m.end_completion = utime, line, 1.0 if done else 0.5, 0.0
    m.completed, m.n_lines, m.n_completed = done, n, 0
    return m


def test_drawing_finish_time_preferences_and_ratings(tmp_path, repo):
    st = session.restrict(design.load(repo / "config/studies/drawing-control.toml"), None, 8)
    from hhr.studies.participants import model_for
    base = {"vis=heatmap,control=robot": 350, "vis=vector,control=robot": 260,
            "vis=heatmap,control=user": 450, "vis=vector,control=user": 270}
    for pid in range(8):
        items, answers = [], {}
        for t in st.plan(pid):
            ft = base[t.condition.label] + 5 * pid
            evs = [("LINE_PROGRESS", progress(T0 + int(1e6 * ft * (k + 1) / 3), k, True, 3)) for k in range(3)]
            evs.insert(0, ("LINE_PROGRESS", progress(T0 + 1_000_000, 0, False, 3)))
            items.append((t, evs))
            answers[t.index] = model_for(st, pid).tlx_answer(st, t)
        survey = model_for(st, pid).survey_answer(st)
        survey["preferred"] = "vis=vector,control=robot" if pid < 5 else "vis=vector,control=user"
        store(tmp_path, st, pid, items, answers, survey)
    sd = analysis.collect(st, tmp_path, progress=False)
    assert sd.problems == []
    for r in sd.trials:
        assert r["finish_time_s"] == pytest.approx(base[r["condition"]] + 5 * r["participant"])
    t = [x for x in analysis.test_hypotheses(sd) if x["metric"] == "finish_time_s"][0]
    assert t["test"] == "wilcoxon" and t["n_a"] == 8 and t["effect"] == pytest.approx(-1.0)
    assert t["p"] == pytest.approx(2 / 256)                               # all 8 pairs one way, exact
    html = report.build(st, tmp_path, progress=False).read_text()
    assert "User preference" in html and "Survey ratings: vis" in html and "Survey ratings: control" in html
    # table 8.1: 5 chose VL + RC, 3 chose VL + UC
    row = html.split("Finish time and preference")[1].split("<td>VL + RC</td>")[1].split("</tr>")[0]
    assert row.endswith("<td>5</td>")


def test_session_times_stand_in_for_missing_trial_events(tmp_path, repo):
    st = session.restrict(design.load(repo / "config/studies/compliance.toml"), ["t1"], 1)
    store(tmp_path, st, 0, [(t, sweep(0.03, 0.3)) for t in st.plan(0)])
    write_log(tmp_path / "compliance/p00/t00/bus.lcmlog", sweep(0.03, 0.3))    # the logger missed TRIAL
    state = storage.read_json(tmp_path / "compliance/p00/session.json")
    state["trials"]["0"].update(start_utime=T0, stop_utime=T0 + 10_000_000)
    storage.write_json(tmp_path / "compliance/p00/session.json", state)
    sd = analysis.collect(st, tmp_path, progress=False)
    assert sd.problems == [] and len(sd.trials) == 2
    assert sd.trials[0]["abs_position_mm"] == pytest.approx(30.0)
