"""The hardware rigs, unchanged, against simulated devices at the wire (hhr-sim-hw): the world
is seen only through NatNet, the firmware core on a pty and simulated ODrives; the rigs'
processes come from their procman configs; only the overlay in $HHR_CONFIG_OVERLAY says where
the devices are."""
from __future__ import annotations

import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import lcm

from hhr import msgs
from hhr.bridges.codecs import natnet
from hhr.config import OVERLAY_ENV
from hhr.sim.devices import load_devices, write_overlay

TASK_OVERLAY = '[task]\nsvg = "data/svg/two_lines.svg"\n'


def overlay(tmp_path: Path, devices: str, extra: dict[str, str] = ()) -> Path:
    d = tmp_path / "devices"
    write_overlay(load_devices(devices), d)
    for rel, text in dict(extra).items():
        (d / rel).parent.mkdir(parents=True, exist_ok=True)
        (d / rel).write_text(text)
    return d


def listen_all(url: str):
    lc = lcm.LCM(url)
    seen: dict[str, int] = {}

    def on(ch, data):
        seen[ch] = seen.get(ch, 0) + 1
    lc.subscribe(".*", on)
    return lc, seen


def spin(lc, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        lc.handle_timeout(20)


def test_the_world_reaches_the_bus_only_as_truth_and_the_devices_speak_their_protocols(lcm_url, tmp_path, repo):
    dev = overlay(tmp_path, "config/sim/drawing-devices.toml")
    import tomllib
    nn = tomllib.loads((dev / "config/robots/natnet.toml").read_text())
    # listen where Motive streams, as hhr-natnet would
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    rx.bind(("", nn["data_port"]))
    rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                  struct.pack("4s4s", socket.inet_aton(nn["multicast_group"]), socket.inet_aton("127.0.0.1")))
    rx.settimeout(0.5)
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, **{OVERLAY_ENV: str(dev)}, HHR_RUN_DIR=str(tmp_path))
    lc, seen = listen_all(lcm_url)
    proc = subprocess.Popen(["hhr-sim-hw", "--config", "config/sim/drawing.toml", "--devices",
                             "config/sim/drawing-devices.toml", "--duration", "30"],
                            cwd=repo, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "hhr-sim-hw: world at bus time" in proc.stdout.readline()
        frames = []
        end = time.monotonic() + 20
        while len(frames) < 20 and time.monotonic() < end:
            try:
                frames.append(natnet.parse_packet(rx.recv(65536), (4, 1)))
            except socket.timeout:
                pass
        assert len(frames) >= 20, "no NatNet frames from the simulated Motive"
        nums = [f.frame_number for f in frames if f is not None]
        assert nums == sorted(nums) and all(f.bodies and f.bodies[0].id == 1 for f in frames)
        # Motive's stamps: exposure before transmit, by about the world's 13 ms mocap latency (10 MHz clock)
        lat = [(f.stamp_transmit - f.stamp_mid_exposure) / 1e7 for f in frames]
        assert all(0.005 < x < 0.5 for x in lat), lat
        # the command channel answers as Motive's does
        cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        cmd.settimeout(5)
        cmd.sendto(natnet.encode_request(natnet.NAT_CONNECT, "Ping"), ("127.0.0.1", nn["command_port"]))
        info = natnet.parse_command_reply(cmd.recv(65536))
        assert isinstance(info, natnet.ServerInfo) and info.app_name == "Motive"
        assert info.hires_clock_hz == 10_000_000
        # the devices are where the overlay says: the wrist board's pty and the two ODrives'
        for name in ("tty-wrist", "odrive0", "odrive1"):
            assert os.path.exists(dev / name), name
        spin(lc, 3.0)
        assert seen.get("TRUTH_ROBOT", 0) > 100 and seen.get("TRUTH_TIP", 0) > 100
        # (LCM_SELF_TEST: liblcm's own, when a process opens the bus)
        assert all(ch.startswith("TRUTH_") or ch == "LCM_SELF_TEST" for ch in seen), sorted(seen)
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err


def run_rig(repo, tmp_path, lcm_url, procman: str, until: str, dev: Path, timeout_s: float, env_extra=()):
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_LOG_ROOT=str(tmp_path), HHR_SIM_DURATION="120",
               **{OVERLAY_ENV: str(dev)}, **dict(env_extra))
    from hhr.demo import RIG_RT_PRIORITY

    def rt():  # as `make demo RIG=*-hw-sim` runs it (hhr.demo.realtime_rig)
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RIG_RT_PRIORITY))
        except OSError:
            pass
    proc = subprocess.Popen([sys.executable, "-m", "hhr.cli", "rig", "run", procman, "--script", "start-sim",
                             "--until-exit", until, "--no-status"],
                            cwd=repo, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=rt)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        # the runner stops every command of the rig on SIGINT (killed, they would run on as orphans)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        err += f"\n(test: the rig had not finished after {timeout_s} s)"
    p = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    (run_dir,) = [d for d in tmp_path.iterdir() if d.is_dir() and d.name != "devices"]
    return p, run_dir


def test_drawing_hw_rig_draws_against_simulated_devices(lcm_url, tmp_path, repo):
    from hhr.reports.drawing import analyse
    dev = overlay(tmp_path, "config/sim/drawing-devices.toml",
                  {"config/drawing.toml": TASK_OVERLAY, "config/viewer.toml": "[server]\nport = 0\n"})
    p, run_dir = run_rig(repo, tmp_path, lcm_url, "procman/drawing-hw.procman", "planner", dev, 400)
    assert p.returncode == 0, p.stderr[-3000:]
    log = run_dir / "bus.lcmlog"
    r = analyse(log, repo / "config/drawing.toml", ["task.svg=data/svg/two_lines.svg"])
    assert r.n_lines == 2 and r.n_completed == 2, r
    # the targets are mean <= 0.5 mm, worst <= 6 mm on the whole phrase; a short task's figure is
    # mostly its start, where the planner waits for the robot to be ready (was < 2.0 before it did).
    # The worst sample follows the simulated world's own lag on a loaded machine (6.4 mm once in CI,
    # 0.6-2.9 mm quiet); the planner taking its target for the tip gave 18 mm: 10 mm tells them apart
    assert r.tip_err_mean_mm < 1.0 and r.tip_err_max_mm < 10.0, r
    # the rig's inputs came from the bridges: IMU from the wrist board, MOCAP from hhr-natnet,
    # a five-joint JOINT_STATE merged from the ODrives' and the servo board's
    counts: dict[str, int] = {}
    n5 = True
    for ev in lcm.EventLog(str(log)):
        counts[ev.channel] = counts.get(ev.channel, 0) + 1
        if ev.channel == "JOINT_STATE":
            n5 &= msgs.joint_state2_t.decode(ev.data).n == 5
    for ch in ("IMU", "MOCAP_ROBOT", "JOINT_STATE_DELTA", "JOINT_STATE_WRIST", "JOINT_STATE", "JOINT_CMD",
               "STATE_ROBOT"):
        assert counts.get(ch, 0) > 100, (ch, counts)
    assert n5
    # and no process of the rig subscribed to ground truth
    from hhr.truth import readers_in_log
    assert readers_in_log(log) == {}
