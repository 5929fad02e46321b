"""hhr-eskf and hhr-ik ask for SCHED_FIFO from their rig configs (config/eskf.toml,
config/robots/*.toml: process.rt_priority); RIG_STATUS says what they got, and
where the machine refuses (here: the capability dropped) they run normally and
say why."""
from __future__ import annotations

import os
import shutil
import subprocess
import time

import lcm
import pytest

from conftest import REPO, program
from hhr import msgs

DEADLINE_S = 30.0


def fifo_permitted() -> bool:
    return subprocess.run(["chrt", "-f", "1", "true"], capture_output=True).returncode == 0


def sched_policy(pid: int) -> int:
    """Field 41 of /proc/PID/stat: 0 SCHED_OTHER, 1 SCHED_FIFO."""
    stat = open(f"/proc/{pid}/stat").read()
    return int(stat.rsplit(")", 1)[1].split()[38])


def commands():
    return {"hhr-eskf": [program("hhr-eskf"), "--config", str(REPO / "config/eskf.toml")],
            "hhr-ik": [program("hhr-ik"), "--robot", "five_axis", "--config",
                       str(REPO / "config/robots/five_axis.toml")]}


def status_of(lcm_url, procs) -> dict:
    """Feed an IMU sample and a state each 10 ms until every process has reported once."""
    lc = lcm.LCM(lcm_url)
    got = {}

    def on_status(_c, d):
        m = msgs.process_status_t.decode(d)
        got[m.process] = (dict(zip(m.counter_name, m.counter_value)), m.message)
    lc.subscribe("RIG_STATUS", on_status)
    t_end, u = time.monotonic() + DEADLINE_S, 1_000_000_000
    k = 0
    while time.monotonic() < t_end and not all(p in got for p in procs):
        imu = msgs.imu_t()
        imu.utime, imu.seq, imu.accel = u, k, (0.0, 0.0, 9.81)
        lc.publish("IMU", imu.encode())
        st = msgs.state2_t()
        st.utime, st.quat = u, (1.0, 0.0, 0.0, 0.0)
        lc.publish("STATE_ROBOT", st.encode())
        u += 100_000        # 0.1 s of bus time a round: a report within 10 rounds
        k += 1
        lc.handle_timeout(10)
    return got


def run(lcm_url, prefix=()):
    procs = {name: subprocess.Popen([*prefix, *cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, cmd in commands().items()}
    try:
        got = status_of(lcm_url, procs)
        policies = {n: sched_policy(p.pid) for n, p in procs.items() if p.poll() is None}
    finally:
        errs = {}
        for n, p in procs.items():
            p.terminate()
            errs[n] = p.communicate(timeout=DEADLINE_S)[1]
    return got, policies, errs


@pytest.mark.skipif(not fifo_permitted(), reason="this machine does not permit SCHED_FIFO")
def test_eskf_and_ik_run_fifo_from_their_rig_configs(lcm_url):
    got, policies, errs = run(lcm_url)
    for name in ("hhr-eskf", "hhr-ik"):
        assert name in got, (name, errs[name])
        counters, _ = got[name]
        assert counters["rt_priority"] == 50, counters
        assert policies[name] == 1, policies      # SCHED_FIFO, seen by the kernel


@pytest.mark.skipif(shutil.which("setpriv") is None or os.geteuid() != 0,
                    reason="needs root and setpriv to take CAP_SYS_NICE away")
def test_refused_priority_is_said_in_rig_status(lcm_url):
    drop = ["setpriv", "--inh-caps=-sys_nice", "--bounding-set=-sys_nice", "--"]
    got, policies, errs = run(lcm_url, prefix=drop)
    for name in ("hhr-eskf", "hhr-ik"):
        assert name in got, (name, errs[name])
        counters, message = got[name]
        assert counters["rt_priority"] == 0 and policies[name] == 0
        assert "refused" in message and "normal priority" in message, message
        assert "refused" in errs[name]
