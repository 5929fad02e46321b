"""A short spray-assistance study (thesis ch. 7.3) end to end on the real spray
rig and bus: simulated participants sweep the single-axis robot across the
torso (config/sim/spray-torso.toml) in the three modes, hhr-eskf, hhr-paint and
hhr-spray-planner run as in procman/spray-sim.procman, and the report comes
from the trials' logs. Short trials (10 s of the raster, the patches pattern:
its lowest discs lie on the raster's first rows) keep it quick."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np


def hhr(*args, env, timeout=600, cwd=None):
    return subprocess.run([sys.executable, "-m", "hhr.cli", *args], env=env, capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def last_paint_state(log: Path):
    import lcm
    from hhr import msgs
    from hhr.paint_wire import PaintMirror
    last, trial, mirror = None, [], PaintMirror()
    for ev in lcm.EventLog(str(log), "r"):
        if ev.channel == "PAINT_STATE":
            mirror.apply(msgs.paint_update_t.decode(ev.data))
            last = mirror.view()
        elif ev.channel == "TRIAL":
            trial.append(msgs.trial_event2_t.decode(ev.data))
    return last, trial


def test_short_spray_study_end_to_end(lcm_url, repo, tmp_path):
    from hhr.msgs import trial_event2_t as E
    study = (repo / "config/studies/spray-assistance.toml").read_text().replace("duration_s = 90", "duration_s = 10")
    assert study.count("duration_s = 10") == 3
    study_file = tmp_path / "spray-pilot.toml"
    study_file.write_text(study)
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_STUDY_ROOT=str(tmp_path / "studies"))
    p = hhr("study", "sim", str(study_file), "--tasks", "round2", "--participants", "2", "--speed", "1",
            env=env, cwd=repo)
    assert p.returncode == 0, p.stderr[-3000:]
    root = tmp_path / "studies" / "spray-assistance"
    orders = []
    for pid in (0, 1):
        state = json.loads((root / f"p{pid:02d}" / "session.json").read_text())
        recs = [state["trials"][k] for k in ("0", "1", "2")]
        assert [r["status"] for r in recs] == ["done"] * 3
        orders.append([r["condition"] for r in recs])
        for k, rec in zip(("0", "1", "2"), recs):
            tdir = root / f"p{pid:02d}" / rec["dir"]
            world = tomllib.loads((tdir / "sim.toml").read_text())
            assert world["hand"]["path"] == "waypoints" and world["hand"]["error"]["speed_var"] == 0.0
            trigger = world["robot"]["trigger"]
            if rec["condition"] == "mode=manual":
                # the person presses over the discs only: several short presses, not one long hold
                assert 2 <= len(trigger) and all(b - a < 3.0 for a, b in trigger), trigger
            else:
                assert trigger == [[0.3, 10000.0]]   # the dead man's switch held
            paint, evs = last_paint_state(tdir / "bus.lcmlog")
            assert [e.event for e in evs][:2] == [E.EVENT_START, E.EVENT_STOP]
            assert paint is not None and paint.mesh == "torso-spots" and paint.n_cells > 20000
            req = np.asarray(paint.required) > 0.5
            on = np.asarray(paint.paint)
            assert on[req].mean() > 0.01, (rec["condition"], on[req].mean())   # paint landed on the discs
            assert (tdir / "paint.png").stat().st_size > 10_000
            answers = json.loads((tdir / "answers.json").read_text())   # one pattern per block: TLX each
            assert set(answers["tlx"]["ratings"]) >= {"mental", "physical", "effort"}
    assert orders[0] == ["mode=manual", "mode=semi", "mode=auto"]
    assert orders[1] == ["mode=manual", "mode=auto", "mode=semi"]   # permutations: participant 1's order
    data = json.loads((root / "report" / "data.json").read_text())
    assert data["problems"] == [] and len(data["trials"]) == 6
    for r in data["trials"]:
        assert r["cells"] > 20000 and 0.0 < r["mse"] < 2.0, r
        if r["condition"] != "mode=manual":
            # the planner sprays only where it pays: the score only rises (a manual
            # person's ten seconds may well overspray more than they fill)
            assert r["final_score"] > 0 and r["completion_s"] > 0, r
    html = (root / "report" / "index.html").read_text()
    assert "MSE per cell" in html and "mse.png" in html and "tlx" in html.lower()
