"""Every rig log begins with its manifest: hhr-logger writes LOG_MANIFEST as the
first event from its own command line (--rig) and the files the rig config
names, so the log says what made it whether hhr's runner or procman started it."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import lcm

from conftest import program
from hhr import msgs
from hhr.lcmlog import LogReader


def run_logger(repo, log, lcm_url, *args, env=None, publish=None):
    p = subprocess.Popen([program("hhr-logger"), "--force", *args, str(log)], cwd=repo,
                         env=dict(os.environ, LCM_DEFAULT_URL=lcm_url, **(env or {})),
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while (not log.exists() or log.stat().st_size == 0) and time.monotonic() < deadline:
        time.sleep(0.05)
    if publish:
        lc = lcm.LCM(lcm_url)
        for _ in range(20):
            lc.publish(*publish)
            time.sleep(0.02)
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    return err


def test_rig_log_begins_with_its_manifest(repo, tmp_path, lcm_url):
    log = tmp_path / "bus.lcmlog"
    m = msgs.imu_t()
    m.utime, m.seq = 5, 1
    run_logger(repo, log, lcm_url, "--rig", "procman/sim-world.procman", publish=("IMU", m.encode()))
    with LogReader(log) as r:
        events = list(r)
    assert events[0].channel == "LOG_MANIFEST" and events[0].number == 0
    assert any(e.channel == "IMU" for e in events[1:])
    man = msgs.log_manifest_t.decode(events[0].data)
    assert man.rig == "sim-world" and man.rig_config_path == "procman/sim-world.procman"
    assert man.rig_config == (repo / "procman/sim-world.procman").read_text()
    # the files the config names, with their text as they were
    files = dict(zip(man.file_path, man.file_text))
    assert files["config/sim/world.toml"] == (repo / "config/sim/world.toml").read_text()
    assert "config/sim/world.toml: seed = 1" in man.seeds
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True).stdout.strip()
    assert man.revision.split("+")[0] == head
    versions = dict(zip(man.version_name, man.version_value))
    assert versions["lcm"].count(".") == 2 and versions["hhr"] and "compiler" in versions
    assert "hhr-logger" in man.command_line and "--rig procman/sim-world.procman" in man.command_line


def test_manifest_follows_variables_and_nested_files(repo, tmp_path, lcm_url):
    """A study trial's world comes from ${HHR_TRIAL_SIM}; the robot file from the world."""
    world = tmp_path / "trial-sim.toml"
    world.write_text('seed = 42\nrobot = "config/robots/five_axis.toml"\n')
    rig = tmp_path / "t.procman"
    rig.write_text('cmd "sim" { exec = "hhr-sim --config ${HHR_TRIAL_SIM}"; }\n')
    log = tmp_path / "bus.lcmlog"
    run_logger(repo, log, lcm_url, "--rig", str(rig), env={"HHR_TRIAL_SIM": str(world)})
    from hhr.lcmlog import read_manifest
    man = read_manifest(log)
    assert str(world) in man.file_path and "config/robots/five_axis.toml" in man.file_path
    assert f"{world}: seed = 42" in man.seeds


def test_log_info_shows_the_manifest(repo, tmp_path, lcm_url):
    log = tmp_path / "bus.lcmlog"
    run_logger(repo, log, lcm_url, "--rig", "procman/sim-world.procman")
    r = subprocess.run([sys.executable, "-m", "hhr.cli", "log", "info", str(log)], capture_output=True, text=True,
                       timeout=120, cwd=repo)
    assert r.returncode == 0, r.stderr
    assert "recorded: rig sim-world (procman/sim-world.procman), revision" in r.stdout
    assert "config/sim/world.toml: seed = 1" in r.stdout
    j = json.loads(subprocess.run([sys.executable, "-m", "hhr.cli", "log", "info", "--json", str(log)],
                                  capture_output=True, text=True, timeout=120, cwd=repo).stdout)
    assert j["manifest"]["rig"] == "sim-world"
    full = subprocess.run([sys.executable, "-m", "hhr.cli", "log", "info", "--manifest", str(log)],
                          capture_output=True, text=True, timeout=120, cwd=repo).stdout
    assert (repo / "config/sim/world.toml").read_text() in full


def test_a_log_without_manifest_says_so(tmp_path):
    log = tmp_path / "old.lcmlog"
    w = lcm.EventLog(str(log), "w", overwrite=True)
    w.write_event(1, "X", b"abc")
    w.close()
    r = subprocess.run([sys.executable, "-m", "hhr.cli", "log", "info", str(log)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and "no LOG_MANIFEST" in r.stdout
