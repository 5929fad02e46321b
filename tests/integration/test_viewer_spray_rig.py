"""The spray rig shows its paint live in the viewer: procman/spray-sim.procman writes
the target as the viewer's scene (viewer-scene) and runs hhr-viewer; a chromium page
opened on the running rig gets PAINT_STATE for that mesh and the plate's colours
change as the planner sprays it."""
from __future__ import annotations

import io
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hhr.process import stop_child
from hhr.viewer.launch import CHROMIUM, CHROMIUM_ARGS

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (tools/apt-packages.txt)")
OUT = Path(__file__).resolve().parents[2] / "test-output" / "viewer"


def viewer_url(run_dir: Path) -> str | None:
    p = run_dir / "viewer.stdout"
    for line in p.read_text().splitlines() if p.exists() else []:
        if "serving http" in line:
            return line.split("serving ", 1)[1].split(" ")[0]
    return None


def test_paint_is_shown_live_on_the_running_spray_rig(lcm_url, tmp_path, repo):
    from playwright.sync_api import sync_playwright
    from hhr.demo import manual_trigger
    # manual mode: the simulated person holds the trigger over the plate (as make demo's
    # manual run), so paint lands whatever the planner decides
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_LOG_ROOT=str(tmp_path), HHR_SIM_SPEED="1",
               HHR_SIM_DURATION="60", HHR_SPRAY_MODE="manual")
    rig = subprocess.Popen([sys.executable, "-m", "hhr.cli", "rig", "run", "procman/spray-sim.procman",
                            "--script", "start", "--until-exit", "sim", "--no-status", "--args", "viewer=--port=0",
                            "--args", f"sim=--set robot.trigger={manual_trigger(60.0)}"],
                           cwd=repo, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url, run_dir, deadline = None, None, time.monotonic() + 90
        while url is None and time.monotonic() < deadline and rig.poll() is None:
            dirs = [d for d in tmp_path.iterdir() if d.name.startswith("spray-sim-")]
            if dirs:
                run_dir = dirs[0]
                url = viewer_url(run_dir)
            time.sleep(0.2)
        assert url, f"the rig's viewer did not start: {rig.poll()} {list(tmp_path.iterdir())}"
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
            page = b.new_page(viewport={"width": 960, "height": 540})
            page.goto(url + "?aa=0")
            page.wait_for_function("hhrViewerState.sceneLoaded && hhrViewerState.paint.length === 1 && "
                                   "hhrViewerState.paint[0] !== null", timeout=90000, polling=250)
            first = page.evaluate("hhrViewerState.paint[0]")
            assert first["mesh"] == "plate"
            OUT.mkdir(parents=True, exist_ok=True)
            # every face's colour now, and how many differ from it later
            page.evaluate("window.__c0 = Array.from({length: hhrViewerState.paint[0].n}, "
                          "(_, i) => hhrViewerState.faceColor('plate', i))")
            changed = """() => window.__c0.filter((b, i) => { const c = hhrViewerState.faceColor('plate', i);
                return Math.abs(c[0] - b[0]) + Math.abs(c[1] - b[1]) + Math.abs(c[2] - b[2]) > 0.2; }).length"""
            shot0 = page.screenshot(path=str(OUT / "spray-rig-0.png"))
            # the planner sprays: faces of the plate change colour while the rig runs
            page.wait_for_function(f"({changed})() >= 50", timeout=90000, polling=500)
            page.wait_for_timeout(1000)
            n_changed = page.evaluate(f"({changed})()")
            last = page.evaluate("hhrViewerState.paint[0]")
            errors = page.evaluate("hhrViewerState.errors")
            shot1 = page.screenshot(path=str(OUT / "spray-rig-1.png"))
            b.close()
        assert not errors, errors
        assert last["id"] != first["id"] and last["u"] > first["u"]     # live: newer paint states arrived
        assert n_changed >= 50
        # what is on screen changed too (the plate is drawn, not only the page's state)
        img0 = np.asarray(Image.open(io.BytesIO(shot0)).convert("RGB")).astype(int)
        img1 = np.asarray(Image.open(io.BytesIO(shot1)).convert("RGB")).astype(int)
        assert (np.abs(img1 - img0).sum(axis=2) > 60).sum() > 200
    finally:
        stop_child(rig, 30)
