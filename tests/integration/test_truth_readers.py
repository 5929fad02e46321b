"""No process in any rig reads ground truth but the declared readers.

Each simulated rig runs from its procman config for a few seconds of sim time;
every process reports its subscriptions in RIG_STATUS (``sub:<channel>``
counters: hhr.bus for Python, hhr/process.hpp for C++), the test
listens on the rig's bus, and the check (hhr.truth.truth_readers) names any process that
subscribes to a TRUTH_* channel without being declared in
config/truth_readers.toml. A process that never reports is a failure too (what
it reads is unknown). The last test makes a controller read the truth (the
drawing planner's oracle tip) and shows the check catches it.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import lcm
import pytest

from hhr import msgs
from hhr.process import stop_child
from hhr.rig import load
from hhr.truth import declared_readers, is_truth, truth_readers

REPO = Path(__file__).resolve().parents[2]

# rig -> (script, the command whose exit ends the run, extra environment, commands that run once and exit)
RIGS = {
    "drawing-sim": ("start", "sim", {"HHR_SIM_DURATION": "4"}, ()),
    "drawing-lab": ("start", "sim", {"HHR_SIM_DURATION": "4"}, ()),   # drawing-sim on two deputies, all here
    "spray-sim": ("start", "sim", {"HHR_SIM_DURATION": "4", "HHR_SPRAY_MODE": "auto"}, ("viewer-scene",)),
    "sim-world": ("start", "sim", {"HHR_SIM_DURATION": "3"}, ()),
    "compliance-sim": ("start", "sim", {"HHR_SIM_DURATION": "3", "HHR_TRIAL_SIM": "config/sim/world.toml"}, ()),
    "alignment": (None, None, {}, ()),
    "viewer": ("start", None, {}, ()),
    # a hardware rig, unchanged, against simulated devices at the wire (its script "start-sim")
    "inkjet-hw": ("start-sim", "world", {"HHR_SIM_DURATION": "4", "HHR_SPRAY_MODE": "auto"}, ("viewer-scene",)),
}
# hardware rigs run here against simulated devices: their hhr-sim-hw devices config, and the
# commands that are the simulated devices, not the rig (the world shows itself only through the
# devices' interfaces and TRUTH_*, and reports no RIG_STATUS)
SIM_DEVICES = {"inkjet-hw": ("config/sim/inkjet-devices.toml", ("world",))}
# Configs not run here, and why. A new rig must go in RIGS or here.
NOT_RUN = {
    "drawing-hw": "hardware: needs the devices (run against simulated devices by the hardware-rig tests)",
    "spray-hw": "hardware: needs the devices (run against simulated devices by the hardware-rig tests)",
    "replay": "plays a log back: hhr log play subscribes to nothing; its monitor (hhr bus stats) listens to "
              "every channel to count what arrived, as the logger does",
}


def test_every_rig_is_checked_or_says_why_not():
    rigs = {p.stem for p in (REPO / "procman").glob("*.procman")}
    missing = rigs - set(RIGS) - set(NOT_RUN)
    assert not missing, f"rigs neither run by this test nor listed in NOT_RUN: {sorted(missing)}"


def test_is_truth_matches_channels_and_patterns():
    assert is_truth("TRUTH_ROBOT") and is_truth("TRUTH_PAINT_STATE") and is_truth(".*") and is_truth("TRUTH_.*")
    assert not is_truth("STATE_ROBOT") and not is_truth("MOCAP_.*") and not is_truth("PAINT_STATE")


def run_rig(rig: str, tmp_path: Path, lcm_url: str, extra_args: dict | None = None) -> list:
    """Run the rig from its procman config (``extra_args``: command -> options appended for
    this run, as ``hhr rig run --args``); the RIG_STATUS messages heard on its bus meanwhile."""
    from hhr.rig import load
    script, until, env_add, _ = RIGS[rig]
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_LOG_ROOT=str(tmp_path), HHR_SIM_SPEED="1", **env_add)
    if rig in SIM_DEVICES:
        from hhr.config import OVERLAY_ENV
        from hhr.sim.devices import load_devices, write_overlay
        write_overlay(load_devices(SIM_DEVICES[rig][0]), tmp_path / "devices")
        env[OVERLAY_ENV] = str(tmp_path / "devices")
    args = dict(extra_args or {})
    if any(c.id == "viewer" for c in load(REPO / "procman" / f"{rig}.procman").commands):
        args.setdefault("viewer", "--port=0")   # never the fixed port another run may hold
    cmd = [sys.executable, "-m", "hhr.cli", "rig", "run", f"procman/{rig}.procman", "--no-status"]
    for k, v in args.items():
        cmd += ["--args", f"{k}={v}"]
    cmd += ["--script", script] if script else []
    cmd += ["--until-exit", until] if until else ["--for", "8"]
    lc = lcm.LCM(lcm_url)
    heard = []
    lc.subscribe("RIG_STATUS", lambda _c, d: heard.append(msgs.process_status_t.decode(d)))
    p = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while p.poll() is None and time.monotonic() < deadline:
            lc.handle_timeout(100)
        while lc.handle_timeout(100):
            pass
        assert p.poll() is not None, f"{rig}: still running after 300 s"
        err = p.stderr.read()
        assert p.returncode == 0, f"{rig}: {err[-3000:]}"
    finally:
        stop_child(p, 30)
    return heard


def reported(statuses) -> set[str]:
    """Processes that reported themselves (their subscriptions with them), not the runner for them."""
    return {m.process for m in statuses if m.reporter != "runner"}


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_no_process_but_the_declared_readers_subscribes_to_truth(rig, tmp_path, lcm_url):
    statuses = run_rig(rig, tmp_path, lcm_url)
    declared = declared_readers()
    readers = truth_readers(statuses, declared)
    assert readers == {}, f"{rig}: TRUTH_* read in the loop by {readers} (declared: {sorted(declared)})"
    once = set(RIGS[rig][3]) | set(SIM_DEVICES.get(rig, ("", ()))[1])
    ids = {c.id for c in load(REPO / "procman" / f"{rig}.procman").commands}
    silent = ids - reported(statuses) - set(declared) - once
    assert not silent, f"{rig}: never reported their subscriptions in RIG_STATUS: {sorted(silent)}"


def test_the_check_fails_when_a_controller_reads_the_truth(tmp_path, lcm_url):
    """The drawing planner made to step on the simulator's TRUTH_TIP (its oracle option):
    the same check names it."""
    statuses = run_rig("drawing-sim", tmp_path, lcm_url,
                       {"planner": "--set reach.tip_source=truth"})
    readers = truth_readers(statuses)
    assert readers == {"planner": ["TRUTH_TIP"]}, readers
