"""Every documented command works as written (README.md, docs/*.md, bench/README.md).

Two kinds of command are read out of the documents:

* **runnable** ones, the lines of a fenced block whose info string is
  ``sh test`` (optionally ``sh test timeout=SECONDS``, default 240 per line):
  run here, in order, from the repository root, on a private LCM port, each
  with that time limit. A command that is still running at its limit fails
  the test: a documented command either ends on its own or takes a duration.
* **documented** ones, every other line of a fenced ``sh`` block and every
  inline code span that is a whole command (``./hhr …``, ``hhr …``, ``make …``, ``bench/run …``,
  with leading ``VAR=value`` words; spans with placeholders such as ``LOG``,
  ``…`` or ``<rig>`` are names, not commands): checked without running them.
  ``hhr`` must be written ``./hhr`` (the launcher at the top of the checkout:
  the one that works after ``make setup``); its arguments must parse; a rig
  run's config, ``--script`` and ``--until-exit`` must exist; files named
  under ``procman/`` or ``config/`` must exist; a ``make`` target must exist.

So a documentation change that breaks a command fails ``make test``.
"""
from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), REPO / "bench" / "README.md"]
DEFAULT_TIMEOUT_S = 240

_FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```", re.S | re.M)
_INLINE = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
_ASSIGN = re.compile(r"^[A-Z_][A-Z0-9_]*=")
# words that mark a span as a template, not a command
_PLACEHOLDER = re.compile(r"…|\.\.\.|<[^>]*>|\[|\||\b[A-Z]{2,}\b(?!=)|\bN\b")


def _strip_comment(line: str) -> str:
    try:
        words = shlex.split(line, comments=True)
    except ValueError:
        return line.strip()
    return shlex.join(words) if words else ""


def _program(words: list[str]) -> tuple[list[str], list[str]]:
    """(leading VAR=value words, the rest)."""
    i = 0
    while i < len(words) and _ASSIGN.match(words[i]):
        i += 1
    return words[:i], words[i:]


def commands(doc: Path):
    """(kind, line number, command text, timeout) of every command in a document."""
    text = doc.read_text()
    out = []
    fenced_spans = []
    for m in _FENCE.finditer(text):
        info = m.group(1).split()
        fenced_spans.append((m.start(), m.end()))
        lang = info[0] if info else ""
        if lang not in ("sh", "bash", "shell", "console", ""):
            continue
        runnable = "test" in info[1:]
        timeout = DEFAULT_TIMEOUT_S
        for word in info[1:]:
            if word.startswith("timeout="):
                timeout = float(word.split("=", 1)[1])
        first_line = text.count("\n", 0, m.start(2)) + 1
        for k, raw in enumerate(m.group(2).splitlines()):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            cmd = _strip_comment(line)
            try:
                _, prog = _program(shlex.split(cmd)) if cmd else ([], [])
            except ValueError:   # unbalanced quotes: a command is then reported broken, prose skipped
                prog = cmd.split()[:1]
                if prog and prog[0] in ("hhr", "./hhr", "make", "bench/run"):
                    out.append(("doc", first_line + k, cmd, timeout))
                continue
            if not prog or prog[0] not in ("hhr", "./hhr", "make", "bench/run"):
                continue
            if not runnable and _PLACEHOLDER.search(raw.split("#", 1)[0]):
                continue
            out.append(("run" if runnable else "doc", first_line + k, cmd, timeout))
    for m in _INLINE.finditer(text):
        if any(a <= m.start() < b for a, b in fenced_spans):
            continue
        span = m.group(1).strip()
        try:
            words = shlex.split(span)
        except ValueError:
            continue
        _, prog = _program(words)
        if len(prog) < 2 or prog[0] not in ("hhr", "./hhr", "make", "bench/run") or _PLACEHOLDER.search(span):
            continue
        if prog[0] in ("hhr", "./hhr") and (len(prog) < 3 or is_name_in_prose(span)):
            continue      # `hhr demo`, `hhr log info`: the name of a command in prose
        out.append(("doc", text.count("\n", 0, m.start()) + 1, span, 0))
    return out


def make_targets() -> set[str]:
    text = (REPO / "Makefile").read_text()
    targets = set(re.findall(r"^([A-Za-z0-9_.-]+)\s*:", text, re.M))
    targets |= {f"bench-{p.stem}" for p in (REPO / "bench").glob("*.sh")}
    return targets


def bench_sources(name: str) -> str:
    """The text of bench/NAME.sh and the Python it runs (bench/*.py, or a module run with -m)."""
    sh = (REPO / "bench" / f"{name}.sh").read_text()
    text = sh
    for py in re.findall(r"bench/([A-Za-z0-9_]+\.py)", sh):
        if (REPO / "bench" / py).is_file():
            text += (REPO / "bench" / py).read_text()
    for mod in re.findall(r"python -m (hhr(?:\.[A-Za-z0-9_]+)+)", sh):
        f = REPO / "py_modules" / (mod.replace(".", "/") + ".py")
        if f.is_file():
            text += f.read_text()
    return text


def _parse(argv):
    """(args, None) or (None, argparse's complaint)."""
    import contextlib
    import io
    from hhr import cli
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            return cli.build_parser().parse_args(argv), None
    except SystemExit as e:
        return None, err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else f"exit {e.code}"


def is_name_in_prose(span: str) -> bool:
    """`hhr log info` in a sentence names a command whose arguments the sentence describes."""
    _, prog = _program(shlex.split(span))
    if prog[0] not in ("hhr", "./hhr"):
        return False
    _, why = _parse(prog[1:])
    return why is not None and "arguments are required" in why


def check_static(cmd: str) -> str | None:
    """What is wrong with a documented command, or None."""
    problems = []
    env_words, prog = _program(shlex.split(cmd))
    if prog[0] == "hhr":
        problems.append("write `./hhr` (the checkout's launcher): a bare `hhr` is not on PATH after `make setup`")
    if prog[0] == "make":
        targets = [w for w in prog[1:] if not _ASSIGN.match(w) and not w.startswith("-")]
        missing = [t for t in targets if t not in make_targets()]
        if missing:
            return f"no make target {missing}"
        # a bench's variables (make bench-spray QUICK=1) must be ones its script reads
        benches = [t[len("bench-"):] for t in targets if t.startswith("bench-")]
        if len(benches) == 1:
            src = bench_sources(benches[0])
            unread = [w.split("=", 1)[0] for w in env_words + [w for w in prog[1:] if _ASSIGN.match(w)]
                      if not re.search(rf"\b{w.split('=', 1)[0]}\b", src)]
            if unread:
                return f"bench/{benches[0]}.sh reads no {unread}"
        return None
    if prog[0] == "bench/run":
        if not (REPO / "bench" / f"{prog[1]}.sh").exists():
            return f"no bench/{prog[1]}.sh"
        src = bench_sources(prog[1])
        unknown = [o for o in (w.split("=", 1)[0] for w in prog[2:] if w.startswith("--"))
                   if not re.search(re.escape(o) + r"(?![\w-])", src)]
        return f"bench {prog[1]} has no option {unknown}" if unknown else None
    argv = prog[1:]
    args, why = _parse(argv)
    if args is None:
        return "; ".join(problems + [f"hhr rejects these arguments: {why}"])
    for w in argv:
        if w.startswith(("procman/", "config/")) and not (REPO / w).exists():
            problems.append(f"{w}: no such file")
    if getattr(args, "command", None) == "rig" and getattr(args, "rig_command", None) == "run":
        from hhr.rig import load
        cfg = load(REPO / args.config)
        if args.script and args.script not in cfg.scripts:
            problems.append(f"{args.config}: no script {args.script!r} (have: {', '.join(cfg.scripts) or 'none'})")
        if args.until_exit and args.until_exit not in {c.id for c in cfg.commands}:
            problems.append(f"{args.config}: no command {args.until_exit!r}")
    if getattr(args, "command", None) == "study" and hasattr(args, "study") and args.study:
        from hhr.studies import design
        try:
            design.load(design.find(args.study))
        except Exception as e:   # noqa: BLE001 - any failure to find/load is the message
            problems.append(f"study {args.study!r}: {e}")
    return "; ".join(problems) or None


def all_commands():
    for doc in DOCS:
        for kind, line, cmd, timeout in commands(doc):
            yield doc, kind, line, cmd, timeout


def test_documents_have_runnable_commands():
    runnable = [c for c in all_commands() if c[1] == "run"]
    assert any(d.name == "README.md" and d.parent == REPO for d, *_ in runnable), \
        "README.md has no ```sh test block: its commands would go unchecked"


@pytest.mark.parametrize("doc,kind,line,cmd,timeout",
                         [pytest.param(*c, id=f"{c[0].relative_to(REPO)}:{c[2]}") for c in all_commands()])
def test_documented_command_is_valid(doc, kind, line, cmd, timeout):
    problem = check_static(cmd)
    assert problem is None, f"{doc.relative_to(REPO)}:{line}: `{cmd}`: {problem}"


def _blocks():
    """The runnable commands, grouped per document (later commands use earlier ones' output)."""
    out = {}
    for doc, kind, line, cmd, timeout in all_commands():
        if kind == "run":
            out.setdefault(doc, []).append((line, cmd, timeout))
    return [pytest.param(d, cmds, id=str(d.relative_to(REPO))) for d, cmds in out.items()]


@pytest.mark.parametrize("doc,cmds", _blocks())
def test_runnable_commands_run(doc, cmds, lcm_url, tmp_path):
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_VIEWER_PORT=str(20000 + os.getpid() % 9000))
    # the documents speak to a user whose shell knows nothing of the venv: no .venv/bin, build/bin on PATH
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep)
                                  if not p.startswith((str(REPO / ".venv"), str(REPO / "build"))))
    env.pop("VIRTUAL_ENV", None)
    for line, cmd, timeout in cmds:
        where = f"{doc.relative_to(REPO)}:{line}: `{cmd}`"
        log = tmp_path / f"line{line}.log"
        t0 = time.monotonic()
        with open(log, "wb") as out:
            p = subprocess.Popen(["bash", "-c", cmd], cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, start_new_session=True)
            try:
                rc = p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
                tail = log.read_text(errors="replace")[-2000:]
                pytest.fail(f"{where}: still running after {timeout:.0f} s: a documented command must end on "
                            f"its own or take a duration (and say how to stop it)\n{tail}")
        tail = log.read_text(errors="replace")[-3000:]
        assert rc == 0, f"{where}: exit {rc} after {time.monotonic() - t0:.0f} s\n{tail}"
