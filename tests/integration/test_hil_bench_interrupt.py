"""Ctrl-C stops make bench-hil: the rig it is running is stopped with every process it started,
what was measured so far is printed, no further run (the oracle's) starts, and the exit code says
it was interrupted. Before, the rig runner took the Ctrl-C, stopped that one rig and returned, and
the bench went on to the next mode and then to the oracle run."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil

REPO = Path(__file__).resolve().parents[2]


def _started_by(root: Path) -> list[psutil.Process]:
    """Processes whose environment points into the bench's run folder (the rig runner gives every
    command HHR_RUN_DIR under it, the simulated world's boards inherit it)."""
    found = []
    for p in psutil.process_iter(["pid"]):
        try:
            env = p.environ()
        except (psutil.Error, OSError):
            continue
        if any(str(root) in env.get(k, "") for k in ("HHR_RUN_DIR", "HHR_LOG_ROOT")) and p.pid != os.getpid():
            found.append(p)
    return found


def test_ctrl_c_stops_the_bench_and_every_process_it_started(lcm_url, tmp_path):
    keep = tmp_path / "runs"
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url)
    bench = subprocess.Popen([sys.executable, "bench/hil_bench.py", "--rigs", "spray", "--spray-seconds", "5",
                              "--keep", str(keep)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        # wait until the hardware rig runs (its ESKF has started in the first mode)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list(keep.glob("spray-hw/*/manual/eskf.stderr")):
            assert bench.poll() is None, bench.communicate()
            time.sleep(0.2)
        assert list(keep.glob("spray-hw/*/manual/eskf.stderr")), "the rig never started"
        time.sleep(2.0)
        assert _started_by(keep), "no rig process found to stop (the check would prove nothing)"
        os.killpg(bench.pid, signal.SIGINT)   # what Ctrl-C in its terminal does
        out, err = bench.communicate(timeout=90)
    finally:
        if bench.poll() is None:   # it did not stop: stop it, and whatever it started, for the next tests
            os.killpg(bench.pid, signal.SIGTERM)
            try:
                bench.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(bench.pid, signal.SIGKILL)
                bench.wait()
            for p in _started_by(keep):
                p.kill()
    assert bench.returncode == 130, (bench.returncode, err[-2000:])
    assert "interrupted" in err, err[-2000:]
    # what it had: its lines, each marked, and valid JSON
    lines = [json.loads(ln) for ln in out.splitlines() if ln.startswith("{")]
    assert all(ln.get("interrupted") is True for ln in lines), out
    # nothing started after the Ctrl-C: no second mode, no oracle rig
    assert not list(keep.glob("spray-hw/*/semi")), "went on to the next mode"
    assert not (keep / "spray-sim").exists(), "went on to the oracle run"
    # and nothing is left running
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and _started_by(keep):
        time.sleep(0.2)
    left = _started_by(keep)
    assert not left, [(p.pid, p.cmdline()) for p in left]
