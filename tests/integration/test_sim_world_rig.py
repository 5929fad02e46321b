"""The sim-world rig end to end over the real bus: the runner starts the
simulator and logger from the procman config, the log has what the simulator
published, `hhr rig status` sees the running processes, and replaying the log
through procman/replay.procman delivers the same messages at the same timing."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

SIM_SECONDS = 8.0   # 4 s of wall time at x2: long enough to ask for status mid-run
SPEED = 2.0


def hhr(*args, env, timeout=120, check=True, cwd=None):
    p = subprocess.run([sys.executable, "-m", "hhr.cli", *args], env=env, capture_output=True, text=True,
                       timeout=timeout, cwd=cwd)
    if check and p.returncode != 0:
        raise AssertionError(f"hhr {' '.join(args)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return p


@pytest.fixture
def rig_env(lcm_url, tmp_path):
    return dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_LOG_ROOT=str(tmp_path / "logs"),
                HHR_SIM_DURATION=str(SIM_SECONDS), HHR_SIM_SPEED=str(SPEED))


def only_run_dir(root: Path, prefix: str) -> Path:
    dirs = [d for d in root.iterdir() if d.name.startswith(prefix)]
    assert len(dirs) == 1, dirs
    return dirs[0]


def test_record_status_and_replay(rig_env, repo, tmp_path):
    # --- record, and ask for status while it runs
    rig = subprocess.Popen([sys.executable, "-m", "hhr.cli", "rig", "run", "procman/sim-world.procman",
                            "--script", "start", "--until-exit", "sim"], cwd=repo, env=rig_env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while not list((tmp_path / "logs").glob("sim-world-*/sim.stderr")) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    status = hhr("rig", "status", "--wait", "1.2", env=rig_env, cwd=repo)
    out, err = rig.communicate(timeout=60)
    assert rig.returncode == 0, err
    lines = {line.split()[1]: line for line in status.stdout.splitlines()[1:]}
    assert "running" in lines["sim"] and "running" in lines["logger"], status.stdout
    assert "imu=" in lines["sim"]  # the simulator's own counters joined with the runner's view

    run_dir = only_run_dir(tmp_path / "logs", "sim-world-")
    log = run_dir / "bus.lcmlog"
    info = json.loads(hhr("log", "info", str(log), "--json", env=rig_env, cwd=repo).stdout)
    ch = info["channels"]
    n_imu = round(SIM_SECONDS * 1000)
    assert ch["IMU"]["count"] == n_imu and ch["IMU"]["missing"] == 0
    assert ch["IMU"]["bus_rate_hz"] == pytest.approx(1000, rel=1e-3)
    # paced at x2: never ahead of it (a loaded machine may fall behind, which is not an error)
    assert ch["IMU"]["log_rate_hz"] <= 1000 * SPEED * 1.05
    assert ch["MOCAP_ROBOT"]["bus_rate_hz"] == pytest.approx(100, rel=0.01)
    assert ch["MOCAP_ROBOT"]["missing"] == 0
    lat = ch["MOCAP_ROBOT"]["latency_ms"]
    assert lat["p50"] == pytest.approx(13.0) and lat["max"] == pytest.approx(13.0)
    assert ch["TRUTH_ROBOT"]["bus_rate_hz"] == pytest.approx(100, rel=0.01)
    assert ch["RIG_STATUS"]["count"] >= 4
    assert (run_dir / "sim.stderr").read_text().strip().startswith("hhr-sim:")

    # --- replay into a monitor through the replay rig
    hhr("rig", "run", "procman/replay.procman", "--script", "start", "--until-exit", "player",
        "--no-status", "--args", f"player={log}", env=rig_env, cwd=repo, timeout=60)
    replay_dir = only_run_dir(tmp_path / "logs", "replay-")
    seen = json.loads((replay_dir / "monitor.json").read_text())["channels"]
    for name in ("IMU", "MOCAP_ROBOT", "TRUTH_ROBOT"):
        assert seen[name]["count"] == ch[name]["count"], name
        # every channel's type numbers its messages (state2_t.seq since December 2026): no gap
        assert seen[name]["missing"] == 0, (name, seen[name]["missing"])
        # bus time is carried in the messages: identical
        assert seen[name]["bus_first_us"] == ch[name]["bus_first_us"]
        assert seen[name]["bus_last_us"] == ch[name]["bus_last_us"]
        # wall timing is reproduced by hhr log play at speed 1: never faster than recorded
        # (a loaded machine may stretch it, so the upper bound is loose)
        assert seen[name]["log_span_s"] >= ch[name]["log_span_s"] * 0.95 - 0.05
        assert seen[name]["log_span_s"] <= ch[name]["log_span_s"] * 2 + 1
    assert seen["MOCAP_ROBOT"]["latency_ms"]["p50"] == pytest.approx(13.0)
    # the recorded rig's process reports are not replayed (hhr rig status would show them live)
    assert "RIG_STATUS" not in seen and not any(c.startswith("PM_") for c in seen), sorted(seen)
    # nor its manifest (a live logger would record it as its own); the player says what it plays
    assert "LOG_MANIFEST" not in seen, sorted(seen)
    player_err = (replay_dir / "player.stderr").read_text()
    assert "recorded: rig sim-world" in player_err, player_err[-2000:]


def test_log_info_rejects_a_file_that_is_not_a_log(tmp_path, rig_env, repo):
    bad = tmp_path / "junk.lcmlog"
    bad.write_bytes(b"this is not an lcm log" * 10)
    p = hhr("log", "info", str(bad), env=rig_env, cwd=repo, check=False)
    assert p.returncode == 2 and str(bad) in p.stderr
    p = hhr("log", "info", str(tmp_path / "none.lcmlog"), env=rig_env, cwd=repo, check=False)
    assert p.returncode == 2 and "no such log" in p.stderr
