"""hhr-fw-sim (the serial firmware built for the host, firmware/) on a real pty, and hhr-serial-bridge
started against it on a real LCM bus: what the serial bridge's integration tests and
bench/serial_bench.py both run.

    dev = SimDevice("hhr-fw-sim", tmp, "--robot", "single_axis")   # the device; dev.link is its pty
    br = start_bridge("hhr-serial-bridge", "single_axis", dev.link, url)
    bus = BusProbe(url)                                              # every message the bridge publishes
    ...
    stop_child(br); dev.stop()

``SimDevice.events`` reads the sim's event log: what the simulated hardware really did (the ground
truth the tests and the bench score the bridge against).
"""
from __future__ import annotations

import json
import os
import select
import subprocess
import time
from pathlib import Path
from typing import Any, Callable

import lcm

from hhr import msgs
from hhr.bus import SUBSCRIPTION_QUEUE
from hhr.process import stop_child


class SimDevice:
    """hhr-fw-sim on a pty; its event log gives what the simulated hardware really did."""

    def __init__(self, sim_path: str, tmp: Path, *args: str):
        self.link = str(tmp / "ttyFW")
        self.log = tmp / "fw-sim.jsonl"
        self.proc: subprocess.Popen[str] = subprocess.Popen(
            [sim_path, "--link", self.link, "--log", str(self.log), *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = self.proc.stdout, self.proc.stderr
        assert out is not None and err is not None   # both piped
        line = out.readline()
        if "device on" not in line:
            self.stop()
            raise RuntimeError(f"hhr-fw-sim did not start: {line!r} {err.read()}")
        start = self.events("start")[0]
        self.mono0_ns, self.drift = start["mono0_ns"], start["drift"]
        # this process's wall clock minus CLOCK_MONOTONIC, to map bus times onto the device's true clock
        self.wall_minus_mono_ns = time.time_ns() - time.monotonic_ns()

    def events(self, kind: str | None = None) -> list[dict]:
        out = []
        for line in self.log.read_text().splitlines():
            try:
                e = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line being written
            if kind is None or e["ev"] == kind:
                out.append(e)
        return out

    def true_dev_us(self, bus_utime: int) -> float:
        """The device time at which the host's wall clock reads bus_utime (the sim's own clock model)."""
        mono_ns = bus_utime * 1000 - self.wall_minus_mono_ns
        return (mono_ns - self.mono0_ns) * 1e-3 * (1.0 + self.drift)

    def signal(self, sig):
        self.proc.send_signal(sig)

    def stop(self):
        stop_child(self.proc)


class BusProbe:
    """Subscribes to channels and keeps every decoded message with its arrival time."""

    TYPES = {"JOINT_STATE": msgs.joint_state2_t, "JOINT_STATE_WRIST": msgs.joint_state2_t,
             "TRIGGER": msgs.trigger2_t, "RIG_STATUS": msgs.process_status_t,
             "IMU": msgs.imu_t, "VALVE_STATE": msgs.valve_state2_t}

    def __init__(self, url: str):
        self.lc = lcm.LCM(url)
        self.got: dict[str, list] = {k: [] for k in self.TYPES}
        for ch, cls in self.TYPES.items():
            sub = self.lc.subscribe(ch, self._keep(cls))
            # liblcm keeps 30 messages per subscription by default and drops the rest: 150 ms of 200 Hz
            # IMU, less than a loaded machine deschedules a test for (as hhr.bus.Bus does)
            sub.set_queue_capacity(SUBSCRIPTION_QUEUE)

    def _keep(self, cls: Any) -> Callable[[str, bytes], None]:
        def on(channel: str, data: bytes) -> None:
            self.got[channel].append(cls.decode(data))
        return on

    def spin(self, seconds: float, every=None, period_s: float = 0.1):
        """Handle messages for ``seconds``; call ``every()`` each ``period_s`` (a 10 Hz planner)."""
        end = time.monotonic() + seconds
        nxt = 0.0
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= nxt:
                every()
                nxt = time.monotonic() + period_s
            self.lc.handle_timeout(5)

    def spin_for(self, seconds: float):
        """Handle messages until ``seconds`` from now, sleeping in select() (no polling)."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            r, _, _ = select.select([self.lc.fileno()], [], [], left)
            if r:
                self.lc.handle_timeout(0)

    def wait_for(self, pred, timeout_s: float, every=None) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if pred():
                return True
            self.spin(0.02, every)
        return pred()

    def status(self) -> dict:
        """Counters of the last RIG_STATUS from the bridge."""
        st = [s for s in self.got["RIG_STATUS"] if s.process == "serial-bridge"]
        return dict(zip(st[-1].counter_name, st[-1].counter_value)) if st else {}

    def publish(self, ch: str, m):
        self.lc.publish(ch, m.encode())


def now_us() -> int:
    return time.time_ns() // 1000


def start_bridge(exe: str, robot: str, port: str, url: str, *sets: str) -> subprocess.Popen:
    env = dict(os.environ, LCM_DEFAULT_URL=url)
    args = [exe, "--robot", robot, "--port", port]
    for s in sets:
        args += ["--set", s]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

