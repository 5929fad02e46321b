"""procman/alignment.procman as written: every command starts, and the rig aligns.

The test runs each ``exec`` the way procman's deputy builds its argv
(hhr.rig.expand_exec: split, leading NAME=value words as the environment,
${HHR_RUN_DIR} expanded; from the repo root) on the test's private bus, and
stops them with each command's stop_signal.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import tempfile
import time

import lcm

import hhr.msgs as msgs
from conftest import REPO, program
from hhr.rig import expand_exec

RIG = REPO / "procman" / "alignment.procman"
CMD = re.compile(r'cmd\s+"([^"]+)"\s*\{((?:[^{}"]|"[^"]*")*)\}', re.S)   # "${VAR}" inside quotes
ATTR = re.compile(r'(\w+)\s*=\s*"?([^";]*)"?\s*;')


def commands():
    return {name: dict(ATTR.findall(body)) for name, body in CMD.findall(RIG.read_text())}


def test_procman_commands_are_well_formed():
    cmds = commands()
    assert set(cmds) == {"logger", "align", "sim-headset"}
    for name, a in cmds.items():
        assert a["deputy"] == "localhost"
        assert int(a["stop_signal"]) == signal.SIGTERM
        argv, _ = expand_exec(a["exec"], {"HHR_RUN_DIR": "/run"})
        assert len(argv[-1]) > 1, f"{name}: one-character last argument"
        program(argv[0])                     # on PATH or in build/bin
        for arg in argv:
            if arg.startswith("config/"):
                assert (REPO / arg).is_file(), f"{name}: {arg} missing"


def test_rig_from_the_procman_file_aligns(lcm_url, tmp_path):
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_RUN_DIR=str(tmp_path), HHR_RIG="alignment")
    lc = lcm.LCM(lcm_url)
    aligned = []
    lc.subscribe("AR_ALIGNMENT", lambda c, d: aligned.append(msgs.decode(d)))
    procs = {}
    try:
        for name, a in commands().items():
            argv, child_env = expand_exec(a["exec"], env)
            err = tempfile.TemporaryFile(mode="w+")
            procs[name] = (subprocess.Popen([program(argv[0]), *argv[1:]], cwd=REPO, env=child_env,
                                            stdout=subprocess.DEVNULL, stderr=err, start_new_session=True),
                           err, int(a["stop_signal"]))
        # the config's 500 pairs at real time: about 9 s of walking; a guard, not an assertion
        guard = time.monotonic() + 120
        while time.monotonic() < guard and not any(m.status == msgs.alignment2_t.STATUS_ALIGNED
                                                   for m in aligned):
            lc.handle_timeout(100)
            for name, (p, err, _) in procs.items():
                if p.poll() is not None:
                    err.seek(0)
                    raise AssertionError(f"{name} exited with {p.returncode}: {err.read()}")
        first = next(m for m in aligned if m.status == msgs.alignment2_t.STATUS_ALIGNED)
        assert first.n_samples == 500
    finally:
        for name, (p, err, sig) in procs.items():
            if p.poll() is None:
                os.killpg(p.pid, sig)
        for name, (p, err, sig) in procs.items():
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            try:
                os.killpg(p.pid, signal.SIGTERM)   # the logger wrapper's child, if any
            except ProcessLookupError:
                pass
    for name, (p, err, sig) in procs.items():
        err.seek(0)
        assert p.returncode in (0, -sig), f"{name}: exit {p.returncode}: {err.read()}"
    assert (tmp_path / "bus.lcmlog").stat().st_size > 0
