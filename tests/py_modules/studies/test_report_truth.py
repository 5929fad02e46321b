"""A study report tells the truth about its data: a simulated study says so on
its first line and on every questionnaire table, sets its results beside the
thesis's, and leaves out (and lists) a participant who did not finish."""
from __future__ import annotations

import importlib.util
import re
from pathlib import Path

from hhr.studies import analysis, design, report, session, storage
from hhr.studies.participants import model_for

_spec = importlib.util.spec_from_file_location("_ta", Path(__file__).with_name("test_analysis.py"))
ta = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ta)

BASE = {"vis=heatmap,control=robot": 350, "vis=vector,control=robot": 260,
        "vis=heatmap,control=user": 450, "vis=vector,control=user": 270}


def make_study(root, repo, simulated=True):
    st = session.restrict(design.load(repo / "config/studies/drawing-control.toml"), None, 9)
    for pid in range(8):
        items, answers = [], {}
        for t in st.plan(pid):
            ft = BASE[t.condition.label] + 5 * pid
            evs = [("LINE_PROGRESS", ta.progress(ta.T0 + int(1e6 * ft * (k + 1) / 3), k, True, 3)) for k in range(3)]
            evs.insert(0, ("LINE_PROGRESS", ta.progress(ta.T0 + 1_000_000, 0, False, 3)))
            items.append((t, evs))
            answers[t.index] = model_for(st, pid).tlx_answer(st, t)
        survey = model_for(st, pid).survey_answer(st)
        ta.store(root, st, pid, items, answers, survey)
        if simulated:
            storage.write_json(storage.participant_dir(root, st.id, pid) / "participant.json",
                               {"simulated": True, "model": model_for(st, pid).as_dict()})
    # participant 8 stopped at trial 0: its first trial's log exists, with an absurd finish time
    t0 = st.plan(8)[0]
    ta.store(root, st, 8, [(t0, [("LINE_PROGRESS", ta.progress(ta.T0 + 9_000_000_000, k, True, 3)) for k in range(3)])])
    pdir = storage.participant_dir(root, st.id, 8)
    state = storage.read_json(pdir / "session.json")
    state["trials"]["0"]["status"] = "aborted"
    storage.write_json(pdir / "session.json", state)
    if simulated:
        storage.write_json(pdir / "participant.json", {"simulated": True, "model": model_for(st, 8).as_dict()})
    return st


def test_incomplete_participant_is_listed_apart_and_excluded(tmp_path, repo):
    st = make_study(tmp_path, repo)
    sd = analysis.collect(st, tmp_path, progress=False)
    assert sd.participants == list(range(8))
    assert set(sd.incomplete) == {8} and "stopped at trial 0" in sd.incomplete[8]
    assert all(r["participant"] != 8 for r in sd.trials)
    html = report.build(st, tmp_path, progress=False).read_text()
    left = html.split("Participants left out")[1].split("</ul>")[0]
    assert "participant 8: stopped at trial 0" in left
    assert "9000" not in html.split("Finish time and preference")[1].split("</table>")[0]


def test_simulated_report_says_so_first_and_on_every_questionnaire_table(tmp_path, repo):
    st = make_study(tmp_path, repo)
    html = report.build(st, tmp_path, progress=False).read_text()
    body = html.split("<body>", 1)[1].lstrip()
    assert body.startswith('<p class="simulated"') and "SIMULATED DATA" in body.split("\n", 1)[0]
    assert "tlx_mean" in body.split("\n", 1)[0]                     # says how the answers were modelled
    for head in ("NASA-TLX", "Finish time and preference", "Survey ratings: vis", "Survey ratings: control"):
        section = html.split(f"<h2>{head}")[1].split("</table>")[0]
        assert "Simulated answers" in section, head
        assert "Simulated answers" in re.search(r"<caption>(.*?)</caption>", section).group(1)


def test_report_sets_results_beside_the_thesis(tmp_path, repo):
    st = make_study(tmp_path, repo)
    html = report.build(st, tmp_path, progress=False).read_text()
    section = html.split("<h2>Beside the thesis")[1].split("</table>")[0]
    assert "tables 8.1, 8.2, 8.3" in section
    # HM + RC: ours is the mean of 350 + 5 * pid over pids 0..7 = 367.5, the thesis's 348.0
    row = section.split("<td>vis=heatmap,control=robot</td>")[1].split("</tr>")[0]
    cells = re.findall(r"<td>(.*?)</td>", row)
    assert cells[:3] == ["368", "348", "19.5"]       # 3 significant digits
    assert "survey vl_understand mean" in section


def test_real_participants_are_not_labelled_simulated(tmp_path, repo):
    st = make_study(tmp_path, repo, simulated=False)
    html = report.build(st, tmp_path, progress=False).read_text()
    assert "SIMULATED" not in html and "Simulated answers" not in html
