"""From a study folder to tables: each trial's metrics from its log, each
questionnaire's scores, and the study's hypothesis tests.

A trial's moments are the ones its log's TRIAL events bracket: the messages of
the analysed channels whose ``utime`` lies within [START, STOP] of that trial
(the same code reads a real rig's log and a simulated one).
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from hhr.studies import questionnaires as q
from hhr.studies import stats, storage
from hhr.studies.design import Study, matches
from hhr.studies.kinds import AnalysisError, kind_of


def read_trial_log(path: Path, channels: Iterable[str]) -> dict:
    """{channel: [(utime, msg)]} for the wanted channels plus TRIAL, decoding
    nothing else (the IMU at 1 kHz is most of a log and is skipped undecoded)."""
    from hhr import msgs
    from hhr.lcmlog import LogError, LogReader
    wanted = set(channels) | {"TRIAL", "LOG_MANIFEST"}
    out: dict[str, Any] = {c: [] for c in wanted}   # channel -> [(time, message)]; "_bad", "_problems"
    try:
        log = LogReader(path, channels=wanted)
    except LogError as e:
        raise AnalysisError(f"cannot open the log: {e}") from None
    bad = 0
    with log:
        for ts, ch, data in log.iter_raw():
            try:
                m = msgs.decode(data)
            except msgs.DecodeError:
                bad += 1
                continue
            out[ch].append((ts, m))
        out["_problems"] = [f"{path}: {p}" for p in log.problems]
    out["_bad"] = bad
    return out


def segment(data: dict, study_id: str, participant: int, trial: int, fallback: tuple | None = None) -> dict:
    """The trial's part of the log: START..STOP by bus time. ``fallback``
    (start, stop) utimes from the session record stand in when the logger
    missed the events (the runner stamps both with the same bus clock)."""
    from hhr.msgs import trial_event2_t as E
    evs = [m for _, m in data.get("TRIAL", []) if m.study == study_id and m.participant == participant
           and m.trial == trial]
    start = [m.utime for m in evs if m.event == E.EVENT_START]
    stop = [m.utime for m in evs if m.event in (E.EVENT_STOP, E.EVENT_ABORT)]
    if (not start or not stop) and fallback is not None and None not in fallback:
        start, stop = start or [fallback[0]], stop or [fallback[1]]
    if not start or not stop:
        raise AnalysisError(f"the log has no TRIAL START/STOP for participant {participant} trial {trial}")
    if any(m.event == E.EVENT_ABORT for m in evs):
        raise AnalysisError(f"participant {participant} trial {trial} was aborted")
    s0, s1 = start[-1], stop[-1]
    seg = {"_start_utime": s0, "_stop_utime": s1}
    for ch, items in data.items():
        if ch.startswith("_") or ch == "TRIAL":
            continue
        seg[ch] = [(u, m) for u, m in items if s0 <= m.utime <= s1]
    return seg


@dataclasses.dataclass
class StudyData:
    study: Study
    trials: list[dict]          # one row per analysed trial: participant, trial, task, condition, metrics
    questionnaires: list[dict]  # one row per TLX answer: participant, trial, condition, block, tlx scores
    surveys: dict               # participant -> survey answers
    problems: list[str]         # trials that could not be analysed, and why
    participants: list[int]     # the complete participants: the statistics are theirs alone
    incomplete: dict = dataclasses.field(default_factory=dict)   # participant -> why left out (not finished)
    simulated: dict = dataclasses.field(default_factory=dict)    # participant -> its user model (simulated ones)
    revisions: dict = dataclasses.field(default_factory=dict)    # project revision (the logs' manifests) -> trials


def completeness(pdir: Path, planned: list[int]) -> str | None:
    """None if the participant finished every planned trial (the plan stored in
    participant.json when the session began, else ``planned``) and the survey,
    else what is missing."""
    info = storage.read_json(pdir / "participant.json", {}) or {}
    state = storage.read_json(pdir / "session.json", {}) or {}
    planned = [t["index"] for t in info.get("trials", [])] or planned
    recs = state.get("trials", {})
    for idx in planned:
        st = recs.get(str(idx), {}).get("status")
        if st != "done":
            return (f"stopped at trial {idx} of {len(planned)} ({st or 'not started'}); "
                    f"{sum(1 for i in planned if recs.get(str(i), {}).get('status') == 'done')} trials done")
    if state.get("survey") == "pending":
        return "every trial done, but the end-of-study survey is missing"
    return None


def collect(study: Study, root: Path | None = None, progress: bool = True) -> StudyData:
    """Read every stored participant's trials and answers."""
    from tqdm import tqdm
    root = storage.study_root(root)
    kind = kind_of(study)
    parts, incomplete, simulated = [], {}, {}
    for pid, pdir in storage.participants(root, study.id):
        info = storage.read_json(pdir / "participant.json", {}) or {}
        if info.get("simulated"):
            simulated[pid] = info.get("model") or {}
        why = completeness(pdir, [t.index for t in study.plan(pid)])
        if why is not None:
            incomplete[pid] = why
        else:
            parts.append((pid, pdir))
    jobs = []
    for pid, pdir in parts:
        state = storage.read_json(pdir / "session.json", {})
        for key, rec in sorted(state.get("trials", {}).items(), key=lambda kv: int(kv[0])):
            jobs.append((pid, pdir, int(key), rec))
    rows, qrows, problems = [], [], []
    surveys: dict[int, dict] = {}
    revisions: dict[str, int] = {}
    channels = kind.channels(study)
    for pid, pdir, idx, rec in tqdm(jobs, desc=f"{study.id}: trials", unit="trial", disable=not progress,
                                    leave=False):
        where = f"p{pid:02d} trial {idx}"
        if rec.get("status") not in ("done", "ran"):
            problems.append(f"{where}: {rec.get('status')}: {rec.get('detail', 'not finished')}")
            continue
        try:
            task = study.task(rec["task"])
        except KeyError:
            problems.append(f"{where}: task {rec['task']!r} is not in the study file")
            continue
        tdir = pdir / rec["dir"]
        try:
            data = read_trial_log(tdir / "bus.lcmlog", channels)
            problems.extend(f"{where}: damaged log: {p}" for p in data.get("_problems", []))
            man = data.get("LOG_MANIFEST") or []
            rev = man[0][1].revision if man else "(no manifest in the log)"
            revisions[rev] = revisions.get(rev, 0) + 1
            seg = segment(data, study.id, pid, idx, (rec.get("start_utime"), rec.get("stop_utime")))
            met = kind.analyse(study, task, seg)
        except AnalysisError as e:
            problems.append(f"{where}: {e}")
            continue
        row = {"participant": pid, "trial": idx, "task": rec["task"], "condition": rec["condition"],
               "block": rec.get("block", 0), **met}
        rows.append(row)
        ans = storage.read_json(tdir / "answers.json")
        if ans and "tlx" in ans:
            try:
                qrows.append({"participant": pid, "trial": idx, "condition": rec["condition"],
                              "block": rec.get("block", 0), "task": rec["task"], **q.score_tlx(ans["tlx"])})
            except q.AnswerError as e:
                problems.append(f"{where}: answers.json: {e}")
    for pid, pdir in parts:
        sv = storage.read_json(pdir / "survey.json")
        if sv is not None:
            surveys[pid] = sv
    return StudyData(study, rows, qrows, surveys, problems, [p for p, _ in parts], incomplete, simulated,
                     revisions)


def _values(rows, metric, selector, task=None):
    return [r for r in rows if matches(r["condition"], selector) and metric in r
            and (task is None or r["task"] == task) and np.isfinite(r[metric])]


def _paired(study: Study, ra, rb, metric):
    """Pair by (participant, task) when every task is done in every condition,
    else by participant (ch. 8: one phrase per mode): mean per key."""
    by_task = study.trials_layout != "paired"

    def key(r):
        return (r["participant"], r["task"]) if by_task else r["participant"]

    def means(rows):
        d: dict = {}
        for r in rows:
            d.setdefault(key(r), []).append(r[metric])
        return {k: float(np.mean(v)) for k, v in d.items()}
    ma, mb = means(ra), means(rb)
    keys = sorted(set(ma) & set(mb))
    return [ma[k] for k in keys], [mb[k] for k in keys]


def test_hypotheses(sd: StudyData) -> list[dict]:
    out = []
    for h in sd.study.hypotheses:
        rows = sd.questionnaires if h.metric.startswith("tlx") else sd.trials
        tasks = sorted({r["task"] for r in rows}) if h.by_task and not h.metric.startswith("tlx") else [None]
        for task in tasks:
            ra, rb = _values(rows, h.metric, h.a, task), _values(rows, h.metric, h.b, task)
            res = {"metric": h.metric, "a": h.a, "b": h.b, "task": task, "test": h.test,
                   "alternative": h.alternative, "text": h.text}
            try:
                if h.test == "ttest_ind":
                    a, b = [r[h.metric] for r in ra], [r[h.metric] for r in rb]
                else:
                    a, b = _paired(sd.study, ra, rb, h.metric)
                res.update(stats.run(h.test, a, b, h.alternative).as_dict())
            except ValueError as e:
                res["error"] = str(e)
            out.append(res)
    return out


def summary(rows, metric, conditions) -> dict:
    """condition label -> (mean, sd, n) of a metric."""
    out = {}
    for c in conditions:
        v = np.array([r[metric] for r in rows if r["condition"] == c and metric in r and np.isfinite(r[metric])])
        out[c] = (float(v.mean()) if len(v) else math.nan, float(v.std(ddof=1)) if len(v) > 1 else math.nan,
                  int(len(v)))
    return out
