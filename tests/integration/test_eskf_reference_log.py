"""hhr-eskf driven over the real bus from a committed simulator log
(logs/reference/sim-world-6s.lcmlog, made by tools/record-reference-log.sh):
lcm-logplayer replays IMU and mocap, the process estimates, and the estimate
is scored against the log's ground truth, through a mocap dropout."""
from __future__ import annotations

import subprocess
import time

import lcm
import numpy as np

from conftest import read_until, program
from hhr import msgs
from hhr import rotation as rot

LOG = "logs/reference/sim-world-6s.lcmlog"
MARKER = ["--set", "mocap.marker_pos_m=[0.03,0.02,0.06]",
          "--set", "mocap.marker_quat=[0.988771,0.0,0.0,0.149438]"]


def test_eskf_tracks_the_reference_log(lcm_url, repo):
    truth, mocap = {}, []
    for ev in lcm.EventLog(str(repo / LOG)):
        if ev.channel == "TRUTH_ROBOT":
            m = msgs.decode(ev.data)   # a December 2026 log: the deprecated state_t
            truth[m.utime] = m
        elif ev.channel == "MOCAP_ROBOT":
            mocap.append(msgs.rigid_body_t.decode(ev.data))
    untracked = [m.utime for m in mocap if not m.tracked]
    runs, run = [], []
    for u in untracked:   # contiguous dropouts (frames 10 ms apart)
        if run and u - run[-1] > 10_000:
            runs.append(run)
            run = []
        run.append(u)
    runs.append(run)
    gap = max(runs, key=len)
    assert len(gap) >= 10, "the reference log should contain a mocap dropout of 0.1 s or more"

    lc = lcm.LCM(lcm_url)
    states = {}
    sub = lc.subscribe("STATE_ROBOT", lambda ch, d: states.__setitem__(msgs.state2_t.decode(d).utime,
                                                                         msgs.state2_t.decode(d)))
    sub.set_queue_capacity(100000)
    eskf = subprocess.Popen([program("hhr-eskf"), "--config", "config/eskf.toml", *MARKER, "--lcm-url", lcm_url],
                            cwd=repo, stderr=subprocess.PIPE, text=True)
    try:
        # printed once it is subscribed (after its real-time priority line): nothing played is missed
        read_until(eskf.stderr, "listening on", timeout_s=20)
        player = subprocess.Popen([program("lcm-logplayer"), "-e", "IMU|MOCAP_ROBOT", "-l", lcm_url,
                                   str(repo / LOG)], stdout=subprocess.DEVNULL)
        deadline = time.monotonic() + 30
        while player.poll() is None and time.monotonic() < deadline:
            lc.handle_timeout(50)
        # drain until the filter has gone quiet for a second (a loaded machine lags, never loses)
        quiet_since, n, end = time.monotonic(), -1, time.monotonic() + 30
        while time.monotonic() - quiet_since < 1.0 and time.monotonic() < end:
            lc.handle_timeout(50)
            if len(states) != n:
                n, quiet_since = len(states), time.monotonic()
        assert player.returncode == 0
    finally:
        eskf.terminate()
        eskf.wait(timeout=10)
    assert len(states) >= 5900, len(states)          # one state per IMU sample once started
    t0 = min(truth)
    pos_err, rot_err, stale = [], [], []
    for u, t in truth.items():
        s = states.get(u)
        if s is None or u - t0 < 500_000:
            continue
        pos_err.append(np.linalg.norm(np.subtract(s.pos, t.pos)))
        rot_err.append(rot.angle_between(tuple(s.quat), tuple(t.quat)))
        if gap[0] + 80_000 <= u <= gap[-1]:
            stale.append(s.status)
    pos_err, rot_err = np.array(pos_err), np.array(rot_err)
    assert np.mean(pos_err) < 0.5e-3, np.mean(pos_err)  # sub-millimetre through the dropout
    assert np.max(pos_err) < 3e-3, np.max(pos_err)
    assert np.mean(rot_err) < 2e-3
    assert stale and all(s == msgs.state2_t.STATUS_MOCAP_STALE for s in stale), stale
    last = states[max(states)]
    assert last.status == msgs.state2_t.STATUS_OK       # recovered after the dropout


TRACE = "tests/c_modules/eskf/change_indication/sim-world-6s.csv"


def _read_trace(path):
    rows, counters = [], None
    for line in open(path):
        if line.startswith("# counters:"):
            counters = line.split(":", 1)[1].split()
        elif line[0].isdigit():
            rows.append([float(x) for x in line.split(",")])
    return np.array(rows), counters


def test_eskf_replay_matches_the_committed_change_indication_trace(repo, tmp_path):
    """The filter's behaviour on the reference log, row for row: a change shows here and,
    after `make eskf-trace`, as a diff of the committed CSV (PX4 ekf2's change_indication)."""
    out = tmp_path / "trace.csv"
    subprocess.run([str(repo / "tools/eskf-trace.sh"), str(out)], cwd=repo, check=True, timeout=60,
                   capture_output=True)
    again = tmp_path / "again.csv"
    subprocess.run([str(repo / "tools/eskf-trace.sh"), str(again)], cwd=repo, check=True, timeout=60,
                   capture_output=True)
    assert out.read_bytes() == again.read_bytes(), "replay is not deterministic"
    got, got_counters = _read_trace(out)
    want, want_counters = _read_trace(repo / TRACE)
    hint = f"the estimator's behaviour changed: if meant, run `make eskf-trace` and commit {TRACE}"
    assert got.shape == want.shape and len(want) >= 100, (got.shape, want.shape, hint)
    assert got_counters == want_counters, (got_counters, want_counters, hint)
    assert np.array_equal(got[:, :2], want[:, :2]), hint               # sample times and statuses exactly
    worst = np.max(np.abs(got[:, 2:] - want[:, 2:]), axis=0)
    assert np.all(worst <= 2e-6), (dict(zip(open(repo / TRACE).readlines()[1].strip().split(",")[2:],
                                             worst.round(9))), hint)   # a rounding step, no more


def test_eskf_replay_names_a_missing_log(repo, tmp_path):
    r = subprocess.run([program("hhr-eskf"), "--replay", str(tmp_path / "nope.lcmlog")], cwd=repo,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 1 and "cannot read log" in r.stderr and "nope.lcmlog" in r.stderr, r.stderr
    r = subprocess.run([program("hhr-eskf"), "--trace", str(tmp_path / "t.csv")], cwd=repo,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "--trace needs --replay" in r.stderr, r.stderr
