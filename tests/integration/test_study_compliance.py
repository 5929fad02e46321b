"""A short compliance study end to end on the real rig and bus: simulated
participants sweep on procman/compliance-sim.procman, every trial's log keeps
its TRIAL events, the report is built from those logs; and a session that
crashes resumes without losing or redoing finished trials."""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


def hhr(*args, env, timeout=180, cwd=None):
    return subprocess.run([sys.executable, "-m", "hhr.cli", *args], env=env, capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def trial_events(log: Path):
    import lcm
    from hhr import msgs
    out = []
    for ev in lcm.EventLog(str(log), "r"):
        if ev.channel == "TRIAL":
            out.append(msgs.trial_event2_t.decode(ev.data))
    return out


@pytest.fixture
def env(lcm_url, tmp_path):
    return dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_STUDY_ROOT=str(tmp_path / "studies"))


def test_two_participants_two_trials_end_to_end(env, repo, tmp_path):
    from hhr.msgs import trial_event2_t as E
    p = hhr("study", "sim", "compliance", "--tasks", "t1", "--participants", "2", env=env, cwd=repo)
    assert p.returncode == 0, p.stderr
    root = tmp_path / "studies" / "compliance"
    orders = []
    for pid in (0, 1):
        state = json.loads((root / f"p{pid:02d}" / "session.json").read_text())
        assert [state["trials"][k]["status"] for k in ("0", "1")] == ["done", "done"]
        orders.append([state["trials"][k]["condition"] for k in ("0", "1")])
        for k in ("0", "1"):
            rec = state["trials"][k]
            evs = trial_events(root / f"p{pid:02d}" / rec["dir"] / "bus.lcmlog")
            kinds = [e.event for e in evs]
            assert kinds == [E.EVENT_START, E.EVENT_STOP], kinds
            assert {(e.study, e.participant, e.trial, e.condition, e.task) for e in evs} == \
                {("compliance", pid, int(k), rec["condition"], "t1")}
            assert evs[1].utime > evs[0].utime   # bus time: the sweep took > 2 s of sim time
            assert (evs[1].utime - evs[0].utime) / 1e6 > 2.0
    assert orders[0] == orders[1][::-1]   # counterbalanced: p0 and p1 get the two orders
    data = json.loads((root / "report" / "data.json").read_text())
    assert len(data["trials"]) == 4 and data["problems"] == []
    for r in data["trials"]:
        assert 1.0 < r["abs_position_mm"] < 300.0 and r["samples"] > 150
    html = (root / "report" / "index.html").read_text()
    assert "Abs. Position" in html and "abs_position_mm.png" in html
    assert (root / "report" / "abs_position_mm.png").stat().st_size > 1000


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_resume_after_a_crash_keeps_finished_trials(env, repo, tmp_path):
    from hhr.msgs import trial_event2_t as E
    from hhr.studies.questionnaires import PAIRS
    # the compliance study with a TLX after every trial, answers from a file
    study = (repo / "config/studies/compliance.toml").read_text().replace('tlx = "none"', 'tlx = "trial"')
    study_file = tmp_path / "pilot.toml"
    study_file.write_text(study)
    tlx = {"ratings": {"mental": 40, "physical": 60, "temporal": 30, "performance": 20, "effort": 55,
                       "frustration": 10},
           "comparisons": {f"{a}/{b}": a for a, b in PAIRS}}
    answers = tmp_path / "answers.json"
    answers.write_text(json.dumps({"tlx": {"0": tlx, "1": tlx}}))
    args = ["study", "run", str(study_file), "--participant", "1", "--tasks", "t1", "--participants", "2",
            "--answers", str(answers), "--speed", "0"]
    crashed = hhr(*args, env=dict(env, HHR_STUDY_CRASH_AFTER="1"), cwd=repo)
    assert crashed.returncode == 99, crashed.stderr
    pdir = tmp_path / "studies" / "compliance" / "p01"
    state = json.loads((pdir / "session.json").read_text())
    assert state["trials"]["0"]["status"] == "done" and "1" not in state["trials"]
    first_log = _sha(pdir / "t00" / "bus.lcmlog")
    # a second crash in the middle of trial 1: its record says started, its folder is partial
    state["trials"]["1"] = {"status": "started", "attempt": 1, "dir": "t01", "condition": "x", "task": "t1",
                            "block": 1, "questionnaire": True}
    (pdir / "session.json").write_text(json.dumps(state))
    (pdir / "t01").mkdir()
    (pdir / "t01" / "bus.lcmlog").write_bytes(b"partial")

    again = hhr(*args, env=env, cwd=repo)
    assert again.returncode == 2 and "--resume" in again.stderr     # never overwrites a session
    resumed = hhr(*args, "--resume", env=env, cwd=repo)
    assert resumed.returncode == 0, resumed.stderr
    state = json.loads((pdir / "session.json").read_text())
    assert [state["trials"][k]["status"] for k in ("0", "1")] == ["done", "done"]
    assert state["trials"]["1"]["attempt"] == 2
    assert _sha(pdir / "t00" / "bus.lcmlog") == first_log             # trial 0 was not redone
    assert (pdir / "t01.attempt1" / "bus.lcmlog").read_bytes() == b"partial"   # the partial attempt is kept
    for k in ("t00", "t01"):
        stored = json.loads((pdir / k / "answers.json").read_text())
        assert stored["tlx"] == tlx
    kinds = [e.event for e in trial_events(pdir / "t01" / "bus.lcmlog")]
    assert kinds == [E.EVENT_START, E.EVENT_STOP, E.EVENT_QUESTIONNAIRE]
    rep = hhr("study", "report", str(study_file), "--tasks", "t1", "--participants", "2", "--no-progress",
              env=env, cwd=repo)
    assert rep.returncode == 0, rep.stderr
    data = json.loads((tmp_path / "studies" / "compliance" / "report" / "data.json").read_text())
    assert len(data["trials"]) == 2 and len(data["questionnaires"]) == 2
    assert data["questionnaires"][0]["tlx_raw"] == pytest.approx(215 / 6)
