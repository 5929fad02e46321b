"""Every quick-variant hint a bench prints (its start line) is a command that works:
``bench/run NAME --opt ...`` names a bench whose --help lists each option, and
``make bench-NAME VAR=value`` names a bench whose script reads each variable."""
from __future__ import annotations

import os
import re
import shlex
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = [*sorted((REPO / "bench").glob("*.py")), *sorted((REPO / "bench").glob("*.sh"))]
_HINT = re.compile(r"\"((?:make bench-|bench/run )[^\"\n]*)\"")


def hints():
    out = set()
    for src in SOURCES:
        for m in _HINT.finditer(src.read_text()):
            if "NAME" not in m.group(1):          # a placeholder in a docstring
                out.add(m.group(1))
    return sorted(out)


def test_the_benches_print_quick_hints():
    benches = {w.split()[1] if w.startswith("bench/run") else w.split()[1][len("bench-"):] for w in hints()}
    # every bench that runs longer than a minute has one (lcmlog is ~10 s)
    want = {p.stem for p in (REPO / "bench").glob("*.sh")} - {"lcmlog"}
    assert want <= benches, f"benches without a quick variant in their start line: {sorted(want - benches)}"


@pytest.mark.parametrize("hint", hints())
def test_hint_is_a_command_that_works(hint):
    words = shlex.split(hint)
    if words[0] == "make":
        name = words[1][len("bench-"):]
        script = REPO / "bench" / f"{name}.sh"
        assert script.is_file(), f"{hint!r}: no bench/{name}.sh"
        text = script.read_text()
        py = REPO / "bench" / f"{name.replace('-', '_')}_bench.py"
        if py.is_file():
            text += py.read_text()
        for w in words[2:]:
            var = w.split("=", 1)[0]
            assert re.search(rf"\b{var}\b", text), f"{hint!r}: bench/{name}.sh does not read {var}"
        return
    name, opts = words[1], [w for w in words[2:] if w.startswith("--")]
    env = dict(os.environ, PATH=f"{REPO / '.venv/bin'}:{REPO / 'build/bin'}:{os.environ.get('PATH', '')}")
    r = subprocess.run([str(REPO / "bench/run"), name, "--help"], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 0, f"{hint!r}: bench/run {name} --help exited {r.returncode}: {r.stderr[-500:]}"
    for o in opts:
        assert o in r.stdout, f"{hint!r}: bench/run {name} has no option {o}"


def test_the_demos_log_hints_are_commands_that_work():
    # what `make demo` prints after a run: checked as the docs test checks a documented
    # command (arguments parse, the config, its script and --until-exit command exist)
    import sys
    sys.path.insert(0, str(REPO / "tests"))
    from test_docs_commands import check_static

    from hhr.demo import replay_hint
    lines = replay_hint(REPO / "logs" / "drawing-20261221-120000" / "bus.lcmlog").splitlines()
    assert [ln.split(":", 1)[0] for ln in lines] == ["inspect", "replay"]
    for ln in lines:
        cmd = ln.split(":", 1)[1].strip()
        assert cmd.startswith("./hhr ") and check_static(cmd) is None, cmd
