"""Shared fixtures: a private LCM port per test, the repo root, the build's programs."""
from __future__ import annotations

import itertools
import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BUILD_BIN = REPO / "build" / "bin"
# below the ephemeral range (32768+), where a port may already be taken (tools/run-tests.sh)
_ports = itertools.count(int(os.environ.get("HHR_TEST_PORT_BASE", str(10000 + os.getpid() % 100 * 200))) + 1)


@pytest.fixture
def lcm_url(monkeypatch) -> str:
    """A udpm URL on loopback with a port no other test of this run uses; also set as LCM_DEFAULT_URL."""
    url = f"udpm://239.255.76.67:{next(_ports)}?ttl=0&recv_buf_size=4194304"
    monkeypatch.setenv("LCM_DEFAULT_URL", url)
    return url


@pytest.fixture
def repo() -> Path:
    return REPO


# the drawing rig's short task: two lines (drawing_sim_run, and the report that reads its log)
DRAWING_TASK = "task.svg=data/svg/two_lines.svg"


@pytest.fixture(scope="session")
def drawing_sim_run(tmp_path_factory) -> Path:
    """One run of procman/drawing-sim.procman drawing ``DRAWING_TASK`` at HHR_SIM_SPEED=2, until the
    planner has drawn every line (its exit ends the rig), viewer on a free port: the run folder
    (bus.lcmlog, scene.json, each command's stdout/stderr). One run for every test that reads it;
    none writes into it."""
    import subprocess
    import sys
    tmp = tmp_path_factory.mktemp("drawing-rig")
    url = f"udpm://239.255.76.67:{next(_ports)}?ttl=0&recv_buf_size=4194304"
    env = dict(os.environ, LCM_DEFAULT_URL=url, HHR_LOG_ROOT=str(tmp), HHR_SIM_SPEED="2",
               HHR_SIM_DURATION="90")
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "rig", "run", "procman/drawing-sim.procman",
                        "--script", "start", "--until-exit", "planner", "--no-status",
                        "--args", f"planner=--set {DRAWING_TASK}", "--args", "viewer=--port=0"],
                       cwd=REPO, env=env, capture_output=True, text=True, timeout=400)
    assert p.returncode == 0, p.stderr
    (run_dir,) = [d for d in tmp.iterdir() if d.name.startswith("drawing-sim-")]
    return run_dir

def program(name: str) -> str:
    """Path of a built or installed program (build/bin, .venv/bin, PATH); a missing one fails the test."""
    for d in (BUILD_BIN, REPO / ".venv" / "bin"):
        if (d / name).exists():
            return str(d / name)
    found = shutil.which(name)
    assert found, f"{name} is neither in build/bin nor on PATH: run `make build`"
    return found


def read_until(stream, text: str, timeout_s: float = 20.0) -> list[str]:
    """Lines of a child's text ``stream`` up to and including the first that contains ``text``
    (e.g. a process's "listening" line, after whatever it says first, such as its real-time
    priority); AssertionError with what it did say if that line does not come in time or
    the stream ends. Never blocks past the deadline."""
    import os
    import select
    import time
    # Read the file descriptor itself: a text stream's readline() may buffer the next lines,
    # which select() then never reports (the wait would run to the deadline with them in hand).
    fd = stream.fileno()
    lines: list[str] = []
    pending = b""
    deadline = time.monotonic() + timeout_s
    while True:
        while b"\n" in pending:
            raw, pending = pending.split(b"\n", 1)
            lines.append(raw.decode(errors="replace") + "\n")
            if text in lines[-1]:
                return lines
        left = deadline - time.monotonic()
        ready = select.select([fd], [], [], max(left, 0))[0] if left > 0 else []
        if not ready:
            raise AssertionError(f"no line with {text!r} within {timeout_s} s; said: "
                                 f"{''.join(lines) + pending.decode(errors='replace')!r}")
        chunk = os.read(fd, 65536)
        if not chunk:
            raise AssertionError(f"stream ended before a line with {text!r}; said: "
                                 f"{''.join(lines) + pending.decode(errors='replace')!r}")
        pending += chunk


class Heard:
    """What a test hears on its bus: every message of the named channels, decoded, in order,
    and RIG_STATUS always (``Heard(lcm_url, MOCAP_ROBOT=msgs.rigid_body_t)``)."""

    def __init__(self, lcm_url: str, **channels):
        import lcm

        from hhr import msgs
        channels.setdefault("RIG_STATUS", msgs.process_status_t)
        self.lc = lcm.LCM(lcm_url)
        self.got: dict[str, list] = {ch: [] for ch in channels}
        for ch, cls in channels.items():
            self.lc.subscribe(ch, lambda c, d, cls=cls: self.got[c].append(cls.decode(d)))

    def status(self, process: str | None = None):
        """The last RIG_STATUS (of ``process``, if named), or None."""
        st = [s for s in self.got["RIG_STATUS"] if process is None or s.process == process]
        return st[-1] if st else None

    def counters(self, process: str | None = None) -> dict[str, int]:
        st = self.status(process)
        return dict(zip(st.counter_name, st.counter_value)) if st else {}

    def handle(self, timeout_ms: int = 10) -> None:
        self.lc.handle_timeout(timeout_ms)

