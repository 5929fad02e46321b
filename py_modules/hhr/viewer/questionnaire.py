"""Questionnaires as a form in the viewer (issue 10: NASA-TLX after a trial, the
appendix B Likert survey at the end).

The study runner (``hhr study run --answers viewer``) posts a form request to
hhr-viewer (``POST /api/questionnaire``, token), which shows it in every page
that holds the token; the participant fills it in and the page sends the answer
over its WebSocket; hhr-viewer checks it with the study's own validators
(``hhr.studies.questionnaires``: a wrong answer is refused with the item named,
the form stays open) and the runner, polling ``GET /api/questionnaire/ID``,
gets it. Forms live in the viewer's memory: a viewer restarted meanwhile
answers 404, and the runner asks again.
"""
from __future__ import annotations

import itertools
import json
import time
import urllib.error
import urllib.parse
import urllib.request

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


# -- the study runner's side ---------------------------------------------------------
class ViewerError(RuntimeError):
    """The viewer cannot be reached or refused the request (the message says which)."""


def split_url(url: str, token: str | None) -> tuple[str, str]:
    """(base URL, token) from a viewer URL that may carry ``?token=`` (the control URL)."""
    u = urllib.parse.urlsplit(url)
    qs = urllib.parse.parse_qs(u.query)
    token = token or (qs.get("token") or [""])[0]
    if u.scheme not in ("http", "https") or not u.netloc:
        raise ViewerError(f"viewer URL {url!r}: expected http(s)://host:port/")
    if not token:
        raise ViewerError("the viewer's control token is needed: give the control URL (with ?token=) or "
                          "set $HHR_VIEWER_TOKEN")
    return f"{u.scheme}://{u.netloc}", token


def _call(method: str, url: str, token: str, body: dict | None = None, timeout: float = 30.0):
    data = json.dumps(body).encode() if body is not None else None
    req = urllib.request.Request(url, data=data, method=method,
                                 headers={"Authorization": f"Bearer {token}", "Content-Type": "application/json"})
    ctx = None
    if url.startswith("https:"):
        import ssl
        ctx = ssl.create_default_context()
        ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE   # the viewer's self-signed certificate
    try:
        with urllib.request.urlopen(req, timeout=timeout, context=ctx) as r:
            return r.status, json.loads(r.read() or b"null")
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode(errors="replace").strip()


def ask(url: str, token: str | None, request: dict, poll_s: float = 20.0, write=print,
        retry_s: float = 2.0) -> dict:
    """Show a form in the viewer and wait until a participant has answered it.

    ``request``: ``{"kind": "tlx"|"survey", "study", "participant", "trial",
    "condition", "task", "items" (survey)}``. Waits as long as it takes (Ctrl-C
    interrupts); a viewer that is down is tried again every ``retry_s``.
    """
    base, token = split_url(url, token)
    said_down = False
    fid = None
    while True:
        try:
            if fid is None:
                code, body = _call("POST", f"{base}/api/questionnaire", token, request)
                if code == 403:
                    raise ViewerError(f"{base}: the viewer refused the token ({body})")
                if code != 200:
                    raise ViewerError(f"{base}/api/questionnaire: HTTP {code}: {body}")
                fid = body["fid"]
                write(f"questionnaire: waiting for the answer in the viewer ({base}/ with the token)")
            code, body = _call("GET", f"{base}/api/questionnaire/{fid}?wait={poll_s:g}", token,
                               timeout=poll_s + 30)
            said_down = False
            if code == 200 and body.get("answered"):
                return body["answer"]
            if code == 404:          # the viewer restarted and forgot the form: ask again
                fid = None
            elif code != 200:
                raise ViewerError(f"{base}/api/questionnaire/{fid}: HTTP {code}: {body}")
        except (urllib.error.URLError, ConnectionError, TimeoutError) as e:
            if not said_down:     # (a form already open stays open: the next GET finds it, or 404s)
                write(f"questionnaire: the viewer at {base} does not answer ({e}); trying again")
                said_down = True
            time.sleep(retry_s)


def ask_study(url: str, kind: str, study, trial=None, participant: int = -1, write=print) -> dict:
    """The study runner's answer source for ``--answers viewer``: the TLX after ``trial``,
    or the end-of-study survey (``trial`` None), answered in the viewer at ``url``
    (the control URL with ``?token=``, or the token in ``$HHR_VIEWER_TOKEN``)."""
    import os
    req = {"kind": kind, "study": study.id, "participant": participant, "trial": -1, "condition": "", "task": ""}
    if trial is not None:
        req.update(trial=trial.index, condition=trial.condition.label, task=trial.task.id)
    if kind == "survey":
        req["items"] = [{"id": it.id, "text": it.text, "kind": it.kind, "options": list(it.options)}
                        for it in study.survey]
    try:
        return ask(url, os.environ.get("HHR_VIEWER_TOKEN") or None, req, write=write)
    except ViewerError as e:
        from hhr.studies.session import StudyError
        raise StudyError(f"--answers viewer: {e}") from None
