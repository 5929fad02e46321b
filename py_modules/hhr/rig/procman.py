"""The real procman (sheriff + deputy, built by ``make procman``) driven from Python: where its
binaries are, the environment a rig's processes get, a headless sheriff started on a config, and
stopping it with everything it started. ``hhr rig deputy`` / ``hhr rig sheriff``, the real-procman
integration tests and ``make bench-deploy`` use it.

    bin_dir = procman_bin()                          # build/procman/bin (built here if missing)
    sheriff = start_sheriff(config, rig_env(url, run_dir), log=run_dir / "sheriff.log")
    ...
    stop_sheriff(sheriff, url)                       # the sheriff, its deputy's commands, leftovers
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

import psutil

from hhr import REPO_ROOT
from hhr.process import stop_group

PROCMAN_BIN = REPO_ROOT / "build" / "procman" / "bin"


class ProcmanMissing(RuntimeError):
    """procman is not built here and there is no source to build it from (the reason is the text)."""


def rig_path(path: str) -> str:
    """``PATH`` as a rig's processes get it: build/bin and this Python's venv first, then procman's
    binaries, then ``path``."""
    return os.pathsep.join([str(REPO_ROOT / "build" / "bin"), str(Path(sys.executable).parent),
                            str(PROCMAN_BIN), path])


def procman_program(name: str) -> str | None:
    """A procman binary: make procman's build/procman/bin first, then PATH."""
    built = PROCMAN_BIN / name
    return str(built) if built.exists() else shutil.which(name)


def procman_bin() -> Path:
    """build/procman/bin with procman-deputy and procman-sheriff: built here from $PROCMAN_SRC (or
    ../shared/vendor's tarball beside the clone) when missing. ``ProcmanMissing`` when neither is
    there; ``RuntimeError`` (with the build's stderr) when the build fails."""
    if (PROCMAN_BIN / "procman-deputy").exists() and (PROCMAN_BIN / "procman-sheriff").exists():
        return PROCMAN_BIN
    src = os.environ.get("PROCMAN_SRC")
    if not src:
        vendored = sorted((REPO_ROOT.parent / "shared" / "vendor").glob("procman-*.tar.gz"))
        src = str(vendored[-1]) if vendored else None
    if not src:
        raise ProcmanMissing("real procman not built (make procman) and no PROCMAN_SRC to build it from")
    p = subprocess.run([str(REPO_ROOT / "tools" / "build-procman.sh")], env=dict(os.environ, PROCMAN_SRC=src),
                       capture_output=True, text=True, timeout=900)
    if p.returncode != 0:
        raise RuntimeError(f"tools/build-procman.sh failed ({p.returncode}): {p.stderr}")
    return PROCMAN_BIN


def rig_env(lcm_url: str, run_dir: Path, **extra: str) -> dict[str, str]:
    """What a deputy started by `hhr rig deputy` has: PATH, HHR_RUN_DIR, the bus; and nothing
    optional set (no ``HHR_*_ARGS``, ``HHR_RIG``, ``HHR_PROCESS`` from the caller's environment)."""
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_RUN_DIR=str(run_dir), PYTHONUNBUFFERED="1", **extra)
    env["PATH"] = rig_path(env.get("PATH", ""))
    for k in [k for k in env if k.startswith("HHR_") and k.endswith("_ARGS")]:
        del env[k]
    env.pop("HHR_RIG", None)
    env.pop("HHR_PROCESS", None)
    return env


def start_sheriff(config: Path | str, env: dict[str, str], script: str = "start", lone_ranger: bool = True,
                  log: Path | None = None, netns: str | None = None) -> subprocess.Popen[Any]:
    """procman-sheriff headless on ``config``, running ``script`` and then observing, in a session
    of its own (``stop_sheriff`` signals the whole group); ``netns``: inside that network namespace."""
    argv = [str(PROCMAN_BIN / "procman-sheriff"), "--no-gui", "--script", script,
            "--on-script-complete", "observer"] + (["--lone-ranger"] if lone_ranger else []) + [str(config)]
    if netns:
        argv = ["ip", "netns", "exec", netns] + argv
    out: IO[Any] | int = open(log, "w") if log else subprocess.DEVNULL
    return subprocess.Popen(argv, cwd=REPO_ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def ours(lcm_url: str) -> list[psutil.Process]:
    """Every other process whose environment has this bus URL (only this run's, when the URL is its own)."""
    found = []
    for p in psutil.process_iter(["pid"]):
        try:
            if p.pid != os.getpid() and p.environ().get("LCM_DEFAULT_URL") == lcm_url:
                found.append(p)
        except (psutil.Error, OSError):
            pass
    return found


def kill_leftovers(lcm_url: str, timeout_s: float = 30) -> None:
    """Wait up to ``timeout_s`` for every process on ``lcm_url`` to end, then SIGKILL what is left
    (deputies' children run in sessions of their own)."""
    deadline = time.monotonic() + timeout_s
    while ours(lcm_url) and time.monotonic() < deadline:
        time.sleep(0.2)
    for p in ours(lcm_url):
        try:
            p.kill()
        except psutil.Error:
            pass


def stop_sheriff(proc: subprocess.Popen[Any], lcm_url: str, timeout_s: float = 30) -> None:
    """Stop a sheriff (SIGINT to its group, and its lone-ranger deputy's commands with it; SIGKILL
    after ``timeout_s``: ``hhr.process.stop_group``); then ``kill_leftovers``."""
    stop_group(proc, signal.SIGINT, timeout_s)
    kill_leftovers(lcm_url, timeout_s)
