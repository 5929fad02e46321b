"""The study runner's side of the questionnaire form in the viewer (``hhr study run --answers
viewer``): post the form to hhr-viewer, wait for the participant's answer. The viewer's side
(the forms it holds, the checks) is ``hhr.viewer.questionnaire``; the HTTP API is docs/viewer.md.
"""
from __future__ import annotations

import json
import time
import urllib.error
import urllib.parse
import urllib.request

from hhr.studies.errors import StudyError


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
        raise StudyError(f"--answers viewer: {e}") from None
