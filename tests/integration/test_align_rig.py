"""The alignment rig over the real LCM bus: hhr-sim-headset -> hhr-align (+ lcm-logger), then
``hhr align calibrate`` on the recorded log. Real processes, started directly (no runner)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
import time

import lcm
import numpy as np
import pytest

import hhr.msgs as msgs
from conftest import REPO, program
from hhr.ar.align import transform_error
from hhr.process import stop_group
from hhr.rotation import pose_to_matrix

WAIT_S = 120          # a guard against a hung process only; nothing asserts on wall time


def start(args, lcm_url):
    """Start a program in its own process group (the lcm-logger entry point of the lcm wheel
    runs the real logger as a child, which a signal to the wrapper alone would orphan)."""
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url)
    err = tempfile.TemporaryFile(mode="w+")
    p = subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=err,
                         start_new_session=True)
    p.err_file = err
    return p


def stop(p) -> tuple[int, str]:
    """SIGTERM the process's group, wait (hhr.process.stop_group); returns (exit code, stderr)."""
    stop_group(p, signal.SIGTERM, 15)
    try:                         # anything left of its group (a child the wrapper started)
        os.killpg(p.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    p.err_file.seek(0)
    return p.returncode, p.err_file.read()


class Listener:
    def __init__(self, url, channels):
        self.lc = lcm.LCM(url)
        self.got = {ch: [] for ch in channels}
        for ch in channels:
            self.lc.subscribe(ch, lambda c, d: self.got[c].append(msgs.decode(d)))

    def spin_until(self, done, guard_s=WAIT_S):
        t_end = time.monotonic() + guard_s
        while not done() and time.monotonic() < t_end:
            self.lc.handle_timeout(100)
        return done()


def nearest(truth, utime):
    return min(truth, key=lambda m: abs(m.utime - utime))


def test_rig_calibrates_tracks_and_logs(lcm_url, tmp_path):
    log = tmp_path / "bus.lcmlog"
    listener = Listener(lcm_url, ["AR_ALIGNMENT", "TRUTH_ALIGNMENT", "RIG_STATUS"])
    logger = start([program("lcm-logger"), "--quiet", str(log)], lcm_url)
    align = start([program("hhr-align"), "--config", "config/alignment.toml",
                   "--set", "align.n_samples=300"], lcm_url)
    # let hhr-align subscribe before the walk starts (it would calibrate later otherwise)
    listener.spin_until(lambda: False, guard_s=2.0)
    sim = start([program("hhr-sim-headset"), "--config", "config/alignment.toml",
                 "--speed", "3", "--duration", "16"], lcm_url)
    assert listener.spin_until(lambda: sim.poll() is not None), "hhr-sim-headset did not finish"
    listener.spin_until(lambda: False, guard_s=1.0)
    rc_sim, err_sim = stop(sim)
    rc_align, err_align = stop(align)
    stop(logger)
    assert rc_sim == 0, err_sim
    assert rc_align == 0, err_align
    assert "calibrated on 300 pairs" in err_align

    al = listener.got["AR_ALIGNMENT"]
    truth = listener.got["TRUTH_ALIGNMENT"]
    assert truth, "no TRUTH_ALIGNMENT heard"
    aligned = [m for m in al if m.status == msgs.alignment2_t.STATUS_ALIGNED]
    assert any(m.status == msgs.alignment2_t.STATUS_CALIBRATING for m in al)
    assert len(aligned) > 20, f"only {len(aligned)} aligned messages"
    first = aligned[0]
    assert first.n_samples == 300
    tr = nearest(truth, first.utime)
    em = transform_error(pose_to_matrix(first.marker_pos, first.marker_quat),
                         pose_to_matrix(tr.marker_pos, tr.marker_quat))
    assert em[0] < 1e-3 and em[1] < 2e-3, em
    assert abs(first.time_offset_s - tr.time_offset_s) < 2e-3
    # the online world offset stays aligned with the (drifting) truth
    errs = np.array([transform_error(pose_to_matrix(m.pos, m.quat),
                                     pose_to_matrix(nearest(truth, m.utime).pos, nearest(truth, m.utime).quat))
                     for m in aligned[len(aligned) // 2:]])
    assert errs[:, 0].max() < 2e-3 and errs[:, 1].max() < 3e-3, errs.max(axis=0)

    status = {m.process: m for m in listener.got["RIG_STATUS"]}
    assert {"hhr-align", "hhr-sim-headset"} <= set(status)
    counters = dict(zip(status["hhr-align"].counter_name, status["hhr-align"].counter_value))
    assert counters["calibrations"] == 1 and counters["online_updates"] > 100
    assert counters.get("bad_pose", 0) == 0

    # offline: the same log, solved again by the CLI
    assert log.stat().st_size > 0
    out = subprocess.run([program("hhr"), "align", "calibrate", str(log), "--samples", "500", "--json"],
                         cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert res["n_samples"] == 500
    assert res["world_err_mm"] < 1.0 and res["marker_err_mm"] < 1.0
    assert res["world_err_mrad"] < 2.0 and res["marker_err_mrad"] < 2.0
    assert abs(res["offset_err_ms"]) < 2.0


def test_bad_messages_are_counted_and_the_process_keeps_running(lcm_url):
    align = start([program("hhr-align")], lcm_url)
    listener = Listener(lcm_url, ["RIG_STATUS"])
    pub = lcm.LCM(lcm_url)

    def body(utime, pos=(0.0, 0.0, 1.0), quat=(1.0, 0.0, 0.0, 0.0)):
        m = msgs.rigid_body_t()
        m.utime, m.utime_recv, m.body = utime, utime, "HEADSET"
        m.pos, m.quat, m.tracked = list(pos), list(quat), True
        return m

    def report():
        # wait for a report that has counted both kinds: the loop keeps sending both
        def counted(m):
            c = dict(zip(m.counter_name, m.counter_value))
            return c.get("bad_pose", 0) >= 2 and c.get("bad:HEADSET_VO", 0) >= 1
        return [m for m in listener.got["RIG_STATUS"] if m.process == "hhr-align" and counted(m)]

    t = 1_000_000_000
    k = 0
    guard = time.monotonic() + WAIT_S
    while not report() and time.monotonic() < guard and align.poll() is None:
        pub.publish("HEADSET_VO", b"\x00not a message")
        pub.publish("HEADSET_VO", body(t, pos=(float("nan"), 0.0, 1.0)).encode())
        pub.publish("MOCAP_HEADSET", body(t, quat=(0.5, 0.0, 0.0, 0.0)).encode())
        pub.publish("MOCAP_HEADSET", body(t + 1).encode())
        t += 600_000             # bus time advances, so RIG_STATUS comes once a second of it
        k += 1
        listener.spin_until(lambda: False, guard_s=0.1)
    assert align.poll() is None, stop(align)[1]
    rep = report()
    assert rep, "no RIG_STATUS with the bad messages counted"
    c = dict(zip(rep[-1].counter_name, rep[-1].counter_value))
    assert c["bad:HEADSET_VO"] >= 1         # undecodable payload, counted by the bus
    assert c["bad_pose"] >= 2               # NaN position, non-unit quaternion
    assert "quat has norm" in rep[-1].message or "not finite" in rep[-1].message
    rc, err = stop(align)
    assert rc == 0
    assert "malformed" in err


@pytest.mark.parametrize("prog", ["hhr-align", "hhr-sim-headset"])
def test_bad_config_is_rejected_naming_the_key(prog, lcm_url):
    out = subprocess.run([program(prog), "--set", "align.filter_f=3", "--set", "sim.speed=2"],
                         cwd=REPO, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "filter_f" in out.stderr


@pytest.mark.parametrize("prog", ["hhr-align", "hhr-sim-headset"])
def test_help(prog):
    out = subprocess.run([program(prog), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "usage" in out.stdout
