"""The real procman (sheriff + deputy built by tools/build-procman.sh) for tests."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

REPO = Path(__file__).resolve().parents[2]
PROCMAN_BIN = REPO / "build" / "procman" / "bin"


def procman_bin() -> Path:
    """build/procman/bin with procman-deputy and procman-sheriff: built here from
    $PROCMAN_SRC (or ../shared/vendor's tarball beside the clone) when missing;
    skips with the reason when neither is there."""
    if (PROCMAN_BIN / "procman-deputy").exists() and (PROCMAN_BIN / "procman-sheriff").exists():
        return PROCMAN_BIN
    src = os.environ.get("PROCMAN_SRC")
    if not src:
        vendored = sorted((REPO.parent / "shared" / "vendor").glob("procman-*.tar.gz"))
        src = str(vendored[-1]) if vendored else None
    if not src:
        pytest.skip("real procman not built (make procman) and no PROCMAN_SRC to build it from")
    p = subprocess.run([str(REPO / "tools" / "build-procman.sh")], env=dict(os.environ, PROCMAN_SRC=src),
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    return PROCMAN_BIN


def rig_env(lcm_url: str, run_dir: Path, **extra) -> dict:
    """What a deputy started by `hhr rig deputy` has: PATH, HHR_RUN_DIR, the bus."""
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_RUN_DIR=str(run_dir), PYTHONUNBUFFERED="1", **extra)
    env["PATH"] = os.pathsep.join([str(REPO / "build" / "bin"), str(Path(sys.executable).parent),
                                   str(PROCMAN_BIN), env.get("PATH", "")])
    for k in [k for k in env if k.startswith("HHR_") and k.endswith("_ARGS")]:
        del env[k]   # nothing optional set
    env.pop("HHR_RIG", None)
    env.pop("HHR_PROCESS", None)
    return env


def start_sheriff(config: Path | str, env: dict, script: str = "start", lone_ranger: bool = True,
                  log: Path | None = None, netns: str | None = None) -> subprocess.Popen:
    argv = [str(PROCMAN_BIN / "procman-sheriff"), "--no-gui", "--script", script,
            "--on-script-complete", "observer"] + (["--lone-ranger"] if lone_ranger else []) + [str(config)]
    if netns:
        argv = ["ip", "netns", "exec", netns] + argv
    out = open(log, "w") if log else subprocess.DEVNULL
    return subprocess.Popen(argv, cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def ours(lcm_url: str) -> list[psutil.Process]:
    """Every process whose environment has this test's bus URL (only this test's)."""
    found = []
    for p in psutil.process_iter(["pid"]):
        try:
            if p.pid != os.getpid() and p.environ().get("LCM_DEFAULT_URL") == lcm_url:
                found.append(p)
        except (psutil.Error, OSError):
            pass
    return found


def stop(proc: subprocess.Popen, lcm_url: str, timeout_s: float = 30):
    """Stop a sheriff (and its lone-ranger deputy's commands); then SIGKILL whatever
    of this test is left (deputies' children run in sessions of their own)."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    deadline = time.monotonic() + timeout_s
    while ours(lcm_url) and time.monotonic() < deadline:
        time.sleep(0.2)
    for p in ours(lcm_url):
        try:
            p.kill()
        except psutil.Error:
            pass
