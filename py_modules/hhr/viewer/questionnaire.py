"""Questionnaires as a form in the viewer (issue 10: NASA-TLX after a trial, the
appendix B Likert survey at the end).

The study runner (``hhr study run --answers viewer``) posts a form request to
hhr-viewer (``POST /api/questionnaire``, token), which shows it in every page
that holds the token; the participant fills it in and the page sends the answer
over its WebSocket; hhr-viewer checks it with the study's own validators
(``hhr.studies.questionnaires``: a wrong answer is refused with the item named,
the form stays open) and the runner, polling ``GET /api/questionnaire/ID``,
gets it. Forms live in the viewer's memory: a viewer restarted meanwhile
answers 404, and the runner asks again. This is the viewer's side; the runner's
(the HTTP client) is ``hhr.studies.viewer_form``.
"""
from __future__ import annotations

import itertools
import json

KINDS = ("tlx", "survey")


def tlx_spec() -> dict:
    """The NASA-TLX form: six 0..100 scales (steps of 5) and the 15 pairwise comparisons."""
    from hhr.studies import questionnaires as q
    return {"scales": [{"id": s, "title": q.TITLES[s], "question": q.QUESTIONS[s]} for s in q.SCALES],
            "pairs": [[a, b] for a, b in q.PAIRS]}


def check_answer(form: dict, answer) -> dict:
    """The answer as stored, or AnswerError naming the item (the study's own checks)."""
    from hhr.studies import questionnaires as q
    if not isinstance(answer, dict):
        raise q.AnswerError("answer: expected an object")
    if form["kind"] == "tlx":
        extra = set(answer) - {"ratings", "comparisons"}
        if extra:
            raise q.AnswerError(f"tlx: unknown key(s) {', '.join(sorted(extra))}")
        q.score_tlx(answer)      # checks the ratings and, when given, the 15 comparisons
        return {k: answer[k] for k in ("ratings", "comparisons") if k in answer}
    items = [_Item(**it) for it in form["items"]]
    return q.check_survey(items, answer)


class _Item:
    def __init__(self, id, text, kind="likert", options=()):
        self.id, self.text, self.kind, self.options = id, text, kind, tuple(options)


def check_request(body) -> dict:
    """A form request from the study runner -> the form (ValueError naming the field)."""
    if not isinstance(body, dict):
        raise ValueError("expected a JSON object")
    kind = body.get("kind")
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    form = {"kind": kind}
    for k in ("study", "condition", "task", "title"):
        v = body.get(k, "")
        if not isinstance(v, str):
            raise ValueError(f"{k}: expected a string, got {v!r}")
        form[k] = v
    for k in ("participant", "trial"):
        v = body.get(k, -1)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{k}: expected an integer, got {v!r}")
        form[k] = v
    if kind == "tlx":
        form.update(tlx_spec())
    else:
        items = body.get("items")
        if not isinstance(items, list) or not items:
            raise ValueError("items: a survey needs a list of items")
        out = []
        for i, it in enumerate(items):
            if not isinstance(it, dict) or not isinstance(it.get("id"), str) or not isinstance(it.get("text"), str):
                raise ValueError(f"items[{i}]: expected {{id, text, kind, options}}")
            kd = it.get("kind", "likert")
            opts = it.get("options", [])
            if kd not in ("likert", "choice") or not isinstance(opts, list) or (kd == "choice" and not opts):
                raise ValueError(f"items[{i}]: kind likert, or choice with options")
            out.append({"id": it["id"], "text": it["text"], "kind": kd, "options": [str(o) for o in opts]})
        form["items"] = out
    return form


class Forms:
    """The viewer's open and answered forms (in memory)."""

    def __init__(self):
        self._ids = itertools.count(1)
        self.forms: dict[int, dict] = {}
        self.answers: dict[int, dict] = {}

    def open(self, form: dict) -> dict:
        fid = next(self._ids)
        form = {**form, "fid": fid}
        self.forms[fid] = form
        return form

    def pending(self) -> list[dict]:
        return [f for fid, f in self.forms.items() if fid not in self.answers]

    def answer(self, fid, answer) -> dict:
        """Store a page's answer (AnswerError / KeyError say why not)."""
        if fid not in self.forms:
            raise KeyError(f"no form {fid!r}")
        if fid in self.answers:
            raise KeyError(f"form {fid} is already answered")
        stored = check_answer(self.forms[fid], answer)
        self.answers[fid] = stored
        return stored


def frame(form: dict) -> str:
    return json.dumps({"t": "form", **form}, separators=(",", ":"))
