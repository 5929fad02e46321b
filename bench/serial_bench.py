"""The serial link benchmark (``make bench-serial``): hhr-fw-sim on a pty, driven from the LCM bus through hhr-serial-bridge.

Per case (clean, corrupt_1pct, drop_1pct, unplug), repeated, medians printed as one JSON line:

* latency_p50_ms / latency_p99_ms: host-side command-to-actuation latency.
  Start: CLOCK_MONOTONIC read by the bench process immediately before it
  publishes a VALVE_SCHEDULE "open/close now" on the LCM bus. End: the
  CLOCK_MONOTONIC that hhr-fw-sim stamps in its event log when the simulated
  valve pin changes. In between: LCM (UDP multicast on loopback, liblcm's
  receive thread in the bridge), hhr-serial-bridge's select loop and handler,
  the pty, and the firmware core. Not included: a real UART (35 B at
  115 200 baud add 3 ms on the wire) and USB. 50 Hz of alternating
  open/close, published on a fixed 20 ms grid.
* latency_p99_unstalled_ms: the same p99 over only the commands during which
  the machine did not stall (see stall_*): what the software path does when
  it gets the CPU.
* stall_ms_per_s / stalls_per_s / stall_max_ms: one probe process per CPU,
  pinned to it (SCHED_FIFO when allowed, else normal), wakes every 1 ms on an
  absolute timer for the whole case; a wake-up more than 1 ms late is a stall
  of that CPU: the time when not even a real-time process got it (the host
  not running that vCPU). Per CPU, averaged; a latency sample is "stalled"
  if a stall of any CPU overlaps it.
* latency_direct_p99_ms (clean only): pyserial straight to the pty, no LCM,
  no bridge: what the link and firmware add.
* baseline_lcm_rtt_p99_ms / baseline_udp_rtt_p99_ms (clean only): a bare LCM
  ping-pong between two Python processes, and the same over a plain Python
  UDP multicast socket (no liblcm receive thread), in the same run.
* pty_p99_ms / pipe_p99_ms (clean only): one byte from one process to
  another over a bare raw-mode pty, and over a pipe, at 100 Hz. Linux hands
  pty data to the reading side through a kernel workqueue (a kworker at
  normal priority), a pipe wakes the reader directly: the difference is what
  the simulated device's pty costs under load (a real USB-serial adapter's
  host-to-device path has no such hop).
* frames_per_s: valid frames the device took per second from a direct
  pyserial writer sending KEEPALIVE frames as fast as it can for 1 s.
* wrong_actuations: valve changes that are not what a command asked for, in
  state, or in time beyond the bridge's own stated clock uncertainty (half its
  best clock-sync round trip, ``sync_rtt_us``, + 2 ms, at least 3 ms): a
  corrupted frame acted on would show up here. The latency run starts once
  the mapping is good (5 exchanges, best round trip < 2 ms; 15 s at most).
* resync_ms: clean/corrupt/drop: p99 time from a frame the device dropped as
  bad to the next frame it accepted, during the flood (the framing recovers
  at the next delimiter); unplug: median time from the device node
  reappearing to the device receiving the bridge's first valid frame (its
  clock-sync ping), over 3 unplug/replug cycles of 200 ms.
* load_avg: the 1-minute load average at the end of the case.

The ODrive cases (odrive_clean, odrive_reply_drop_1pct; repeats alternate between them): hhr-odrive-bridge
driving three joints on two hhr-odrive-sim drives (firmware 0.5.6, replies at 115 200 Bd) from a 100 Hz
JOINT_CMD of slow sines around well-separated angles (0.3, -0.2, 0.1 rad), for --odrive-s seconds;
in the drop case drive 0 loses 1 % of its replies.

* wrong_axis: joint samples in JOINT_STATE that lie in another joint's band (a reply applied to the wrong
  axis), after the first JOINT_STATE with every joint in its own band.
* off_band: samples in no joint's band after that (a bad reading of any other kind).
* wrong_actuation: axes whose last position setpoint (the drive's input_pos at the end) is not its own
  joint's last command.
* lost_replies_counted: the bridge's lost_replies (timeouts) summed; replies_dropped: what drive 0 dropped;
  resyncs: the bridge's resyncs; joint_state_hz: JOINT_STATE per second.
"""
from __future__ import annotations

import json
import os
import select
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import serial

from hhr import msgs, process
from hhr.bridges.codecs import protocol as p
from hhr.bridges.sims.fw_sim import BusProbe, SimDevice, start_bridge   # as the serial bridge's integration tests

SYNC_TOL_US = 3000  # clock-sync error + the 1 ms control tick

CASES = {
    "clean": (),
    "corrupt_1pct": ("--corrupt", "0.01"),
    "drop_1pct": ("--drop", "0.01"),
    "unplug": (),
    "odrive_clean": (),
    "odrive_reply_drop_1pct": (),
}
ODRIVE_CASES = {"odrive_clean": 0.0, "odrive_reply_drop_1pct": 0.01}
ODRIVE_CENTRES = (0.3, -0.2, 0.1)  # rad; bands of +-0.1 around each, sines of 0.05 inside them

_PROBE = """
import os, sys, time
os.sched_setaffinity(0, {int(sys.argv[2])})
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    fifo = 1
except (PermissionError, OSError, AttributeError):
    fifo = 0
out = open(sys.argv[1], "w", buffering=1)
out.write(f"fifo {fifo}\\n")
t = time.monotonic_ns()
while True:
    t += 1_000_000
    d = t - time.monotonic_ns()
    if d > 0:
        time.sleep(d / 1e9)
    now = time.monotonic_ns()
    if now - t > 1_000_000:
        out.write(f"{t} {now}\\n")
        t = now
"""


class StallProbe:
    """One probe per CPU, pinned, waking every 1 ms (SCHED_FIFO when allowed): a wake-up over 1 ms late is a
    stall of that CPU (the host not running that vCPU); the union over the CPUs is what the path could have met."""

    def __init__(self, tmp: Path):
        import subprocess
        self.t0 = time.monotonic_ns()
        self.paths, self.procs = [], []
        for cpu in sorted(os.sched_getaffinity(0)):
            path = tmp / f"stalls{cpu}.txt"
            self.paths.append(path)
            self.procs.append(subprocess.Popen([sys.executable, "-c", _PROBE, str(path), str(cpu)]))

    def stop(self) -> tuple[list[tuple[int, int]], bool]:
        self.t1 = time.monotonic_ns()
        fifo = True
        self.per_cpu = []
        for proc, path in zip(self.procs, self.paths):
            proc.kill()
            proc.wait()
            lines = path.read_text().splitlines() if path.exists() else []
            fifo &= bool(lines) and lines[0] == "fifo 1"
            self.per_cpu.append([tuple(int(x) for x in ln.split()) for ln in lines[1:] if len(ln.split()) == 2])
        self.stalls = sorted(iv for c in self.per_cpu for iv in c)
        return self.stalls, fifo

    def summary(self) -> dict:
        span_s = (self.t1 - self.t0) / 1e9
        n_cpu = max(1, len(self.per_cpu))
        tot = sum(b - a for a, b in self.stalls) / 1e6
        return {"stall_ms_per_s": tot / span_s / n_cpu, "stalls_per_s": len(self.stalls) / span_s / n_cpu,
                "stall_max_ms": max(((b - a) / 1e6 for a, b in self.stalls), default=0.0)}


def unstalled(samples: list[tuple[int, int]], stalls: list[tuple[int, int]]) -> list[float]:
    """Latencies (ms) of the (start_ns, end_ns) samples that no stall overlapped."""
    return [(b - a) / 1e6 for a, b in samples if not any(sa < b and sb > a for sa, sb in stalls)]


def p99(v) -> float | None:
    return float(np.percentile(v, 99)) if len(v) else None


def pace(t0: float, k: int, period_s: float, spin=None):
    """Wait for the k+1-th tick of a fixed grid (no drift), handling the bus meanwhile if ``spin``."""
    while True:
        left = t0 + (k + 1) * period_s - time.monotonic()
        if left <= 0:
            return
        if spin is not None:
            spin(left)
        else:
            time.sleep(left)


def flood(dev: SimDevice, seconds: float) -> float:
    """Write command frames as fast as the pty takes them; returns valid frames/s the device counted.

    The frames are VALVE_SCHEDULEs (35 B on the wire, a typical command) whose events all lie
    before their from_us, so the device decodes, checks and files them but never actuates.
    """
    s = serial.Serial(dev.link, timeout=0, write_timeout=1)
    frame = p.encode_frame(p.ValveSchedule(from_us=1 << 40, on_us=[1], off_us=[2]))
    batch = frame * 64
    t0 = time.monotonic()
    sent = 0
    while time.monotonic() - t0 < seconds:
        s.write(batch)
        sent += 64
        s.read(65536)  # keep the device's output from backing up
    s.write(p.encode_frame(p.Ping(t1_host_us=0)))
    elapsed = time.monotonic() - t0
    # the device's STATUS counts what it took; read it back
    r = p.FrameReader()
    ok = None
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        for _, m in r.feed(s.read(65536)):
            if isinstance(m, p.Status):
                ok = m.rx_ok
        time.sleep(0.01)
    s.close()
    return (ok or 0) / elapsed


def resync_after_bad(dev: SimDevice, since_ns: int) -> float | None:
    ev = [e for e in dev.events() if e["ev"] in ("rx_bad", "rx_good_after_bad") and e["mono_ns"] >= since_ns]
    gaps, pending = [], None
    for e in ev:
        if e["ev"] == "rx_bad" and pending is None:
            pending = e["mono_ns"]
        elif e["ev"] == "rx_good_after_bad" and pending is not None:
            gaps.append((e["mono_ns"] - pending) / 1e6)
            pending = None
    return float(np.percentile(gaps, 99)) if gaps else None


def latency_run(dev: SimDevice, bus: BusProbe, n: int, unplug_at: set[int],
                tol_us: float = SYNC_TOL_US) -> tuple[list[tuple[int, int]], int, int]:
    """n alternating open/close-now commands at 50 Hz from the bus; returns (publish, actuation) ns pairs, wrong actuations, commands.

    The firmware reports each actuation with the scheduled time it acted on
    (the sim logs it): an actuation is right only if a command asked for that
    state at that time (within the clock-sync tolerance), so a corrupted frame
    that got through with another state or time counts as wrong.
    """
    sent: list[tuple[int, int, int]] = []  # (mono_ns at publish, state asked, bus utime of the event)
    start_ns = time.monotonic_ns()
    t0 = time.monotonic()
    for k in range(n):
        if k in unplug_at:
            dev.signal(signal.SIGUSR1)
        state = 1 - k % 2
        t = time.time_ns() // 1000
        m = msgs.valve_schedule2_t()
        m.utime = t
        m.n_on, m.on_utime = (1, [t]) if state else (0, [])
        m.n_off, m.off_utime = (0, []) if state else (1, [t])
        data = m.encode()
        mono = time.monotonic_ns()
        bus.lc.publish("VALVE_SCHEDULE", data)
        sent.append((mono, state, t))
        pace(t0, k, 0.02, bus.spin_for)
    bus.spin(0.1)
    acted = [e for e in dev.events("actuation") if e["mono_ns"] > start_ns]
    lat, wrong, used = [], 0, set()
    for e in acted:
        if e["sched_us"] == 0:  # the watchdog closing the valve: right if it closed
            wrong += e["open"] != 0
            continue
        match = [i for i, (mono, state, t) in enumerate(sent)
                 if state == e["open"] and i not in used and abs(dev.true_dev_us(t) - e["sched_us"]) < tol_us]
        if not match:
            wrong += 1
            continue
        used.add(match[0])
        lat.append((sent[match[0]][0], e["mono_ns"]))
    return lat, wrong, len(sent)


def direct_latency(dev: SimDevice, n: int) -> list[tuple[int, int]]:
    """Latency without LCM and the bridge: a pyserial writer sending open/close-now frames straight to the pty."""
    s = serial.Serial(dev.link, timeout=0)
    start_ns = time.monotonic_ns()
    sent = []
    t0 = time.monotonic()
    for k in range(n):
        state = 1 - k % 2
        f = p.encode_frame(p.ValveSchedule(from_us=0, on_us=[0] if state else [], off_us=[] if state else [0]), k)
        sent.append(time.monotonic_ns())
        s.write(f)

        def drain(left):
            select.select([s.fileno()], [], [], left)
            s.read(65536)
        pace(t0, k, 0.01, drain)
    time.sleep(0.05)
    s.close()
    acted = [e for e in dev.events("valve") if e["mono_ns"] > start_ns]
    out = []
    for e in acted:
        before = [m for m in sent if m <= e["mono_ns"]]
        if before:
            out.append((before[-1], e["mono_ns"]))
    return out


_ECHO_LCM = """
import lcm, sys
lc = lcm.LCM(sys.argv[1])
lc.subscribe("BENCH_PING", lambda c, d: lc.publish("BENCH_PONG", d))
while True:
    lc.handle()
"""

_ECHO_UDP = """
import socket, struct, sys
grp, port = sys.argv[1], int(sys.argv[2])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
s.bind(("", port))
s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, struct.pack("4s4s", socket.inet_aton(grp), socket.inet_aton("127.0.0.1")))
s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
while True:
    d = s.recv(64)
    if d[:4] == b"PING":
        s.sendto(b"PONG" + d[4:], (grp, port))
"""

GROUP = "239.255.76.67"


def lcm_baseline(port: int, n: int = 200) -> list[tuple[int, int]]:
    """A bare LCM round trip between two Python processes at 50 Hz: what the bus hop alone costs here, now."""
    import lcm
    import subprocess
    url = f"udpm://{GROUP}:{port}?ttl=0"
    echo = subprocess.Popen([sys.executable, "-c", _ECHO_LCM, url])
    try:
        lc = lcm.LCM(url)
        got = []
        lc.subscribe("BENCH_PONG", lambda c, d: got.append((int(d), time.monotonic_ns())))
        end = time.monotonic() + 10  # until the echo answers (its start-up is not the bus's latency)
        while not got and time.monotonic() < end:
            lc.publish("BENCH_PING", str(time.monotonic_ns()).encode())
            lc.handle_timeout(100)
        time.sleep(0.2)
        lc.handle_timeout(0)
        got.clear()
        t0 = time.monotonic()
        for k in range(n):
            lc.publish("BENCH_PING", str(time.monotonic_ns()).encode())
            pace(t0, k, 0.02, lambda left: lc.handle_timeout(max(1, int(left * 1000))))
    finally:
        echo.kill()
        echo.wait()
    return got


def udp_baseline(port: int, n: int = 200) -> list[tuple[int, int]]:
    """The same round trip over plain Python UDP multicast sockets: no liblcm, no receive thread."""
    import socket
    import struct
    import subprocess
    echo = subprocess.Popen([sys.executable, "-c", _ECHO_UDP, GROUP, str(port)])
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    got = []
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("", port))
        s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                     struct.pack("4s4s", socket.inet_aton(GROUP), socket.inet_aton("127.0.0.1")))
        s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        s.setblocking(False)

        def recv(left):
            select.select([s], [], [], left)
            while True:
                try:
                    d = s.recv(64)
                except BlockingIOError:
                    return
                if d[:4] == b"PONG":
                    got.append((int(d[4:]), time.monotonic_ns()))
        end = time.monotonic() + 10  # until the echo answers
        while not got and time.monotonic() < end:
            s.sendto(b"PING" + str(time.monotonic_ns()).encode(), (GROUP, port))
            recv(0.1)
        time.sleep(0.2)
        recv(0)
        got.clear()
        t0 = time.monotonic()
        for k in range(n):
            s.sendto(b"PING" + str(time.monotonic_ns()).encode(), (GROUP, port))
            pace(t0, k, 0.02, recv)
    finally:
        echo.kill()
        echo.wait()
        s.close()
    return got


_READER = """
import os, sys, time
fd, out = int(sys.argv[1]), int(sys.argv[2])
os.write(out, b"ready\\n")
while True:
    d = os.read(fd, 64)
    if not d:
        break
    os.write(out, f"{time.monotonic_ns()}\\n".encode())
"""


def one_way(kind: str, n: int = 300) -> list[tuple[int, int]]:
    """One byte from this process to a reader process over a bare raw-mode pty or a pipe, at 100 Hz:
    the pty's own cost (the kernel hands pty data to the reader through a workqueue) against a pipe's."""
    import pty
    import subprocess
    import tty
    if kind == "pty":
        m, sl = pty.openpty()
        tty.setraw(m)
        tty.setraw(sl)
        wfd, rfd = m, sl
    else:
        rfd, wfd = os.pipe()
    ro, wo = os.pipe()
    p = subprocess.Popen([sys.executable, "-c", _READER, str(rfd), str(wo)], pass_fds=(rfd, wo))
    os.close(wo)
    buf, out = b"", []

    def line(timeout):
        nonlocal buf
        end = time.monotonic() + timeout
        while b"\n" not in buf:
            left = end - time.monotonic()
            r, _, _ = select.select([ro], [], [], max(0.0, left))
            if not r:
                return None
            buf += os.read(ro, 4096)
        ln, buf = buf.split(b"\n", 1)
        return ln
    try:
        if line(10) != b"ready":
            return []
        t0 = time.monotonic()
        for k in range(n):
            t = time.monotonic_ns()
            os.write(wfd, b"x")
            ln = line(1.0)
            if ln is not None:
                out.append((t, int(ln)))
            pace(t0, k, 0.01)
    finally:
        p.kill()
        p.wait()
        for fd in {rfd, wfd, ro}:
            os.close(fd)
    return out


def run_case(case: str, sim: str, bridge: str, n: int, tmp: Path, port: int, bridge_rt: int = 0) -> dict:
    url = f"udpm://{GROUP}:{port}?ttl=0"
    args = ["--seed", str(port), *CASES[case]]
    if case == "unplug":
        args += ["--unplug-ms", "200"]
    probe = StallProbe(tmp)
    dev = SimDevice(sim, tmp, *args)
    if bridge_rt:  # the simulated device stands in for an MCU, which does not share the host's CPUs
        os.sched_setscheduler(dev.proc.pid, os.SCHED_FIFO, os.sched_param(bridge_rt))
    direct, lcm_rtt, udp_rtt, pty1, pipe1 = [], [], [], [], []
    try:
        t_flood = time.monotonic_ns()
        fps = flood(dev, 1.0)
        if case == "clean":
            direct = direct_latency(dev, 100)
            lcm_rtt = lcm_baseline(port + 500)
            udp_rtt = udp_baseline(port + 600)
            pty1, pipe1 = one_way("pty"), one_way("pipe")
        resync = resync_after_bad(dev, t_flood) if case in ("corrupt_1pct", "drop_1pct") else 0.0
        br = start_bridge(bridge, "single_axis", dev.link, url, "auto_home=false",
                          *([f"realtime_priority={bridge_rt}"] if bridge_rt else []))
        bus = BusProbe(url)
        try:
            if not bus.wait_for(lambda: bus.status().get("resyncs", 0) >= 1, 10):
                raise RuntimeError(f"{case}: the bridge never synced")
            # as the tests do: start once the clock mapping is good (5 exchanges, the best within a 2 ms
            # round trip, the fit's last correction slewed in to 0.5 ms); on a loaded machine that can take
            # a while, and until then the mapping is uncertain by half the best round trip (and what is
            # left to slew in), which would show up as mistimed actuations
            bus.wait_for(lambda: bus.status().get("clock_samples", 0) >= 5
                         and bus.status().get("clock_rtt_us", 1 << 30) < 2000
                         and abs(bus.status().get("clock_slew_us", 1 << 30)) < 500, 15)
            rtt_us = bus.status().get("clock_rtt_us", 0)
            tol_us = max(SYNC_TOL_US, rtt_us / 2 + 2000)  # the bridge's own stated uncertainty + a tick
            unplug_at = {n // 4, n // 2, 3 * n // 4} if case == "unplug" else set()
            t_lat = time.monotonic_ns()
            lat, wrong, sent = latency_run(dev, bus, n, unplug_at, tol_us)
            if case == "unplug":
                ev = [e for e in dev.events() if e["ev"] in ("plug", "rx_first") and e["mono_ns"] > t_lat]
                gaps = [(b["mono_ns"] - a["mono_ns"]) / 1e6 for a, b in zip(ev, ev[1:])
                        if a["ev"] == "plug" and b["ev"] == "rx_first"]
                resync = statistics.median(gaps) if gaps else None
        finally:
            process.stop_child(br)
    finally:
        dev.stop()
        stalls, fifo = probe.stop()
    ms = [(b - a) / 1e6 for a, b in lat]
    return {"latency_p50_ms": float(np.percentile(ms, 50)) if ms else None, "latency_p99_ms": p99(ms),
            "latency_p99_unstalled_ms": p99(unstalled(lat, stalls)),
            "frames_per_s": fps, "wrong_actuations": wrong, "resync_ms": resync,
            "acted": len(lat), "commands": sent, "sync_rtt_us": rtt_us,
            "direct_p99_ms": p99([(b - a) / 1e6 for a, b in direct]),
            "direct_p99_unstalled_ms": p99(unstalled(direct, stalls)),
            "lcm_rtt_p99_ms": p99([(b - a) / 1e6 for a, b in lcm_rtt]),
            "lcm_rtt_p99_unstalled_ms": p99(unstalled(lcm_rtt, stalls)),
            "udp_rtt_p99_ms": p99([(b - a) / 1e6 for a, b in udp_rtt]),
            "udp_rtt_p99_unstalled_ms": p99(unstalled(udp_rtt, stalls)),
            "pty_p99_ms": p99([(b - a) / 1e6 for a, b in pty1]),
            "pty_p99_unstalled_ms": p99(unstalled(pty1, stalls)),
            "pipe_p99_ms": p99([(b - a) / 1e6 for a, b in pipe1]),
            "pipe_p99_unstalled_ms": p99(unstalled(pipe1, stalls)),
            "probe_fifo": fifo, **probe.summary(), "load_avg": os.getloadavg()[0]}


def run_odrive_case(drop: float, tmp: Path, port: int, seconds: float, seed: int) -> dict:
    """hhr-odrive-bridge on two hhr-odrive-sim drives for ``seconds`` of JOINT_CMD; see the module doc."""
    import math
    import shutil
    import subprocess

    import lcm
    url = f"udpm://{GROUP}:{port}?ttl=0"
    sims = []
    for k in range(2):
        args = [shutil.which("hhr-odrive-sim"), "--link", str(tmp / f"odrive{k}"), "--report"]
        if k == 0 and drop:
            args += ["--drop-replies", str(drop), "--seed", str(seed)]
        sims.append(subprocess.Popen(args, stdout=subprocess.PIPE, text=True))
        if "ODrive on" not in sims[-1].stdout.readline():
            raise RuntimeError("hhr-odrive-sim did not start")
    gear, offset = 5.0, 0.25
    cfg = tmp / "odrive.toml"
    cfg.write_text("".join(f'[[axes]]\njoint = {j}\nport = "{tmp}/odrive{j // 2}"\naxis = {j % 2}\n'
                           f"turns_per_rad = {gear}\noffset_turns = {offset}\n" for j in range(3)))
    br = subprocess.Popen([shutil.which("hhr-odrive-bridge"), "--config", str(cfg)],
                          env=dict(os.environ, LCM_DEFAULT_URL=url), stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    lc = lcm.LCM(url)
    states, status = [], []
    lc.subscribe("JOINT_STATE", lambda c, d: states.append(msgs.joint_state2_t.decode(d)))
    lc.subscribe("RIG_STATUS", lambda c, d: status.append(msgs.process_status_t.decode(d)))
    last = None
    try:
        t0 = time.monotonic()
        k = 0
        while time.monotonic() - t0 < seconds:
            t = time.monotonic() - t0
            last = [c + 0.05 * math.sin(2 * math.pi * 0.5 * t + j) for j, c in enumerate(ODRIVE_CENTRES)]
            m = msgs.joint_cmd2_t()
            m.utime = time.time_ns() // 1000
            m.n, m.angle = 5, last + [0.0, 0.0]
            m.reachable, m.clamp_dist_m = True, 0.0
            lc.publish("JOINT_CMD", m.encode())
            pace(t0, k, 0.01, lambda left: lc.handle_timeout(max(1, int(left * 1000))))
            k += 1
        end = time.monotonic() + 1.5   # the last RIG_STATUS after the run
        n_status = len(status)
        while time.monotonic() < end and len(status) < n_status + 2:
            lc.handle_timeout(50)
    finally:
        br.terminate()
        br.wait(10)
        reports = []
        for sim in sims:
            sim.terminate()
            out, _ = sim.communicate(timeout=10)
            reports.append(json.loads(out.strip().splitlines()[-1]))
    mine = [s for s in status if s.process == "odrive-bridge"]
    c = dict(zip(mine[-1].counter_name, mine[-1].counter_value)) if mine else {}
    wrong = off = 0
    settled = False
    examples = []
    for k, js in enumerate(states):
        inband = [abs(js.angle[i] - ODRIVE_CENTRES[i]) < 0.1 for i in range(3)]
        if not settled:
            settled = all(inband)
            if not settled:
                continue
        for i in range(3):
            if inband[i]:
                continue
            if any(abs(js.angle[i] - ODRIVE_CENTRES[j]) < 0.1 for j in range(3) if j != i):
                wrong += 1
            else:
                off += 1
            if len(examples) < 3:
                examples.append((k, len(states), i, [round(x, 4) for x in js.angle]))
    if examples:
        print(f"bench-serial: odrive (drop {drop}): samples out of their band (index, of, joint, angles): "
              f"{examples}; bridge counters {c}", file=sys.stderr)
    axes = [reports[0]["axes"][0], reports[0]["axes"][1], reports[1]["axes"][0]]
    wrong_act = sum(abs(ax["input_pos"] - (gear * last[i] + offset)) > 1e-3 for i, ax in enumerate(axes))
    return {"wrong_axis": wrong if settled else None, "off_band": off, "wrong_actuation": wrong_act,
            "lost_replies_counted": c.get("lost_replies", 0), "replies_dropped": reports[0]["replies_dropped"],
            "replies_dropped_busy": reports[0]["replies_dropped_busy"] + reports[1]["replies_dropped_busy"],
            "resyncs": sum(v for k2, v in c.items() if k2.endswith(":resyncs")), "rearms": c.get("rearms", 0),
            "joint_state_hz": len(states) / seconds, "load_avg": os.getloadavg()[0]}


def odrive_cases(cases: list[str], repeats: int, seconds: float, port: int) -> None:
    """The ODrive cases, repeats alternating between them; one JSON line each (medians, sums of counts)."""
    runs = {c: [] for c in cases}
    for r in range(repeats):
        for case in cases:
            port += 1
            with tempfile.TemporaryDirectory(prefix="hhr-bench-odrive-") as tmp:
                runs[case].append(run_odrive_case(ODRIVE_CASES[case], Path(tmp), port, seconds, 7 + r))
    for case in cases:
        rs = runs[case]

        def med(k):
            v = [x[k] for x in rs if x[k] is not None]
            return round(statistics.median(v), 3) if v else None
        print(json.dumps({"bench": "serial", "case": case,
                          "wrong_axis": None if any(x["wrong_axis"] is None for x in rs)
                          else sum(x["wrong_axis"] for x in rs),
                          "lost_replies_counted": sum(x["lost_replies_counted"] for x in rs),
                          "replies_dropped": sum(x["replies_dropped"] for x in rs),
                          "replies_dropped_busy": sum(x["replies_dropped_busy"] for x in rs),
                          "off_band": sum(x["off_band"] for x in rs),
                          "wrong_actuation": sum(x["wrong_actuation"] for x in rs),
                          "resyncs": sum(x["resyncs"] for x in rs), "rearms": sum(x["rearms"] for x in rs),
                          "joint_state_hz": med("joint_state_hz"), "load_avg": med("load_avg"),
                          "repeats": repeats, "seconds": seconds}), flush=True)


START_S = 8.0   # a repeat's processes started and the bridge's clock mapping good, then stopped


def _plan(a, cases, od):
    """The repeats about to run: commands at 50 Hz (the clean case also times its four baselines
    the same length) or odrive_s of JOINT_CMD, each + START_S."""
    from hhr.benchtime import Plan
    steps = [("odrive cases", a.repeats * len(od) * (a.odrive_s + START_S))] if od else []
    for case in (c for c in cases if c not in ODRIVE_CASES):
        probe_s = a.commands / 50.0 * (5 if case == "clean" else 1)
        steps += [(f"{case} {r + 1}/{a.repeats}", probe_s + START_S) for r in range(a.repeats)]
    return Plan("serial", steps, f"{a.repeats} repeats of each case: {a.commands} commands at 50 Hz (clean: and "
                f"4 baselines as long) or {a.odrive_s:g} s of JOINT_CMD to the ODrives, ~{START_S:g} s to start each",
                quick="bench/run serial --repeats 1 --commands 100 --odrive-s 5" if a.repeats > 1 else "")


def main(argv=None) -> int:
    ap = process.parser("bench-serial", __doc__, config=False, bus=False)
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated subset of " + ",".join(CASES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--commands", type=int, default=200, help="latency probes per repeat (50 Hz)")
    ap.add_argument("--odrive-s", type=float, default=10.0, help="seconds of JOINT_CMD per ODrive repeat")
    ap.add_argument("--sim", default="hhr-fw-sim")
    ap.add_argument("--bridge", default="hhr-serial-bridge")
    ap.add_argument("--rt", action="store_true",
                    help="run the bench, hhr-fw-sim, the bridge and the echo processes as SCHED_FIFO (they "
                         "inherit it): the path as deployed with real-time priority, free of other users' load")
    ap.add_argument("--bridge-rt", action="store_true",
                    help="only the bridge (its realtime_priority config) and the simulated device as SCHED_FIFO; "
                         "the bench publishing at normal priority, as a planner would")
    return process.main("bench-serial", ap, run, argv)


def run(proc: process.Process, a) -> int:
    if a.rt and a.bridge_rt:
        return proc.fail("--rt or --bridge-rt, not both", process.EXIT_CONFIG_ERROR)
    if a.rt:
        # not proc.request_realtime, which runs on at normal priority: a --rt figure measured without it
        # would be mislabelled
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))
        except (PermissionError, OSError) as e:
            return proc.fail(f"--rt: cannot get SCHED_FIFO ({e}); needs root or CAP_SYS_NICE",
                             process.EXIT_CONFIG_ERROR)
    import shutil
    sim, bridge = shutil.which(a.sim), shutil.which(a.bridge)
    if not sim or not bridge:
        return proc.fail(f"need {a.sim} and {a.bridge} on PATH (make build)", process.EXIT_CONFIG_ERROR)
    cases = a.cases.split(",")
    for c in cases:
        if c not in CASES:
            return proc.fail(f"unknown case {c!r} (have {', '.join(CASES)})", process.EXIT_CONFIG_ERROR)
    port = 26000 + os.getpid() % 1000
    od = [c for c in cases if c in ODRIVE_CASES]
    plan = _plan(a, cases, od).start()
    if od:
        import shutil as _sh
        if not _sh.which("hhr-odrive-sim") or not _sh.which("hhr-odrive-bridge"):
            return proc.fail("need hhr-odrive-sim and hhr-odrive-bridge on PATH (make build)",
                             process.EXIT_CONFIG_ERROR)
        odrive_cases(od, a.repeats, a.odrive_s, port + 700)
        plan.done()
    for case in [c for c in cases if c not in ODRIVE_CASES]:
        runs = []
        for r in range(a.repeats):
            # the simulator's event log on tmpfs when there is one: a disk write stalling behind other
            # users' I/O would delay the simulated device, not the path measured
            shm = "/dev/shm" if os.access("/dev/shm", os.W_OK) else None
            with tempfile.TemporaryDirectory(prefix="hhr-bench-serial-", dir=shm) as tmp:
                port += 1
                runs.append(run_case(case, sim, bridge, a.commands, Path(tmp), port, 40 if a.bridge_rt else 0))
            plan.done()

        def med(k):
            v = [x[k] for x in runs if x[k] is not None]
            return round(statistics.median(v), 3) if v else None

        keys = ["latency_p50_ms", "latency_p99_ms", "latency_p99_unstalled_ms", "frames_per_s", "resync_ms",
                "sync_rtt_us",
                "stall_ms_per_s", "stalls_per_s", "stall_max_ms", "load_avg"]
        if case == "clean":
            keys += ["direct_p99_ms", "direct_p99_unstalled_ms", "lcm_rtt_p99_ms", "lcm_rtt_p99_unstalled_ms",
                     "udp_rtt_p99_ms", "udp_rtt_p99_unstalled_ms", "pty_p99_ms", "pty_p99_unstalled_ms",
                     "pipe_p99_ms", "pipe_p99_unstalled_ms"]
        out = {"bench": "serial", "case": case, **{k: med(k) for k in keys},
               "wrong_actuations": sum(x["wrong_actuations"] for x in runs), "repeats": a.repeats,
               "acted_per_commands": f"{sum(x['acted'] for x in runs)}/{sum(x['commands'] for x in runs)}",
               "probe_fifo": all(x["probe_fifo"] for x in runs), "rt": "all" if a.rt else "bridge+device" if a.bridge_rt else "none"}
        print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
