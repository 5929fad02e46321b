"""The questionnaire as a form in the viewer (issue 10), end to end: `hhr study run
--answers viewer` runs a short compliance study on the real rig and bus, hhr-viewer
shows its NASA-TLX after each trial and the Likert survey at the end in a real
chromium page holding the token, the participant's answers (typed into the form)
are what the study stores; a page without the token only says a form is open."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from hhr.viewer.launch import CHROMIUM, CHROMIUM_ARGS, Viewer

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (tools/apt-packages.txt)")

SURVEY = '''
[[survey]]
id = "understood"
text = "I understood how the robot was assisting"
[[survey]]
id = "preferred"
text = "I preferred the"
kind = "choice"
options = ["view=detailed", "view=basic"]
'''
RATINGS = [{"mental": 40, "physical": 65, "temporal": 30, "performance": 20, "effort": 55, "frustration": 10},
           {"mental": 70, "physical": 25, "temporal": 50, "performance": 45, "effort": 80, "frustration": 35}]


def set_slider(page, sel, value):
    # what dragging the slider does: a new value and an input event
    page.eval_on_selector(sel, "(e, v) => { e.value = String(v); e.dispatchEvent(new Event('input', {bubbles: true})); }",
                          value)


def test_tlx_and_survey_answered_in_the_viewer(lcm_url, repo, tmp_path):
    from playwright.sync_api import sync_playwright

    from hhr.studies.questionnaires import PAIRS, SCALES
    study = (repo / "config/studies/compliance.toml").read_text().replace('tlx = "none"', 'tlx = "trial"')
    study_file = tmp_path / "pilot.toml"
    study_file.write_text(study + SURVEY)
    viewer = Viewer(lcm_url, None, tmp_path)
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_STUDY_ROOT=str(tmp_path / "studies"))
    env.pop("HHR_VIEWER_TOKEN", None)
    run = None
    try:
        # the token is enforced on the runner's side of the form too
        req = urllib.request.Request(viewer.url.rstrip("/") + "/api/questionnaire", method="POST",
                                     data=json.dumps({"kind": "tlx"}).encode())
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=10)
        assert e.value.code == 403
        run = subprocess.Popen([sys.executable, "-m", "hhr.cli", "study", "run", str(study_file), "--participant",
                                "0", "--tasks", "t1", "--participants", "2", "--answers", "viewer", "--viewer",
                                viewer.control_url, "--speed", "0"], env=env, cwd=repo, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
            page = b.new_page(viewport={"width": 1100, "height": 800})
            errors = []
            page.on("pageerror", lambda ex: errors.append(str(ex)))
            page.goto(viewer.control_url + "&aa=0")
            reader = b.new_page(viewport={"width": 800, "height": 500})
            reader.goto(viewer.url + "?aa=0")
            for k in (0, 1):
                page.wait_for_function(f"hhrViewerState.form && hhrViewerState.form.kind === 'tlx' && "
                                       f"hhrViewerState.form.trial === {k} && hhrViewerState.form.shown",
                                       timeout=120000)
                if k == 0:
                    # a read-only page is told a form is open, and cannot answer it
                    reader.wait_for_selector("#questionnaire.q-note", timeout=20000)
                    assert reader.query_selector("#q-submit") is None
                    # nothing moved yet: the page asks for every item instead of sending
                    page.click("#q-submit")
                    assert "please answer" in page.text_content("#q-msg")
                    assert page.evaluate("hhrViewerState.form.submitted") == 0
                for s in SCALES:
                    set_slider(page, f"#q-{s}", RATINGS[k][s])
                for a, b_ in PAIRS:
                    page.check(f"#q-{a}-{b_}-{a if k == 0 else b_}")
                page.screenshot(path=str(_out() / f"questionnaire-tlx-{k}.png"), full_page=True)
                page.click("#q-submit")
                page.wait_for_function(f"!hhrViewerState.form || hhrViewerState.form.trial !== {k}", timeout=20000)
            page.wait_for_function("hhrViewerState.form && hhrViewerState.form.kind === 'survey'", timeout=120000)
            page.check("#q-understood-4")
            page.check("#q-preferred-view\\=basic")
            page.screenshot(path=str(_out() / "questionnaire-survey.png"), full_page=True)
            page.click("#q-submit")
            page.wait_for_function("hhrViewerState.form === null", timeout=20000)
            assert not errors, errors
            b.close()
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
        assert "waiting for the answer in the viewer" in out + err
    finally:
        if run is not None and run.poll() is None:
            run.kill()
        viewer.close()
    pdir = tmp_path / "studies" / "compliance" / "p00"
    state = json.loads((pdir / "session.json").read_text())
    assert [state["trials"][k]["status"] for k in ("0", "1")] == ["done", "done"]
    for k in (0, 1):
        stored = json.loads((pdir / state["trials"][str(k)]["dir"] / "answers.json").read_text())["tlx"]
        assert stored["ratings"] == RATINGS[k]
        assert stored["comparisons"] == {f"{a}/{b}": (a if k == 0 else b) for a, b in PAIRS}
    assert json.loads((pdir / "survey.json").read_text()) == {"understood": 4, "preferred": "view=basic"}


def _out() -> Path:
    p = Path(__file__).resolve().parents[2] / "test-output" / "viewer"
    p.mkdir(parents=True, exist_ok=True)
    return p
