"""hhr-sim --wait-for: the world's clock starts only once the named processes have reported
themselves on RIG_STATUS (hhr.sim.ready), on the real bus with the real program; the processes
here are the test, reporting as a logger and a viewer would. Not a report: the rig runner's on a
command it started (it exists, not that it listens) and another rig's process of the same name.
On timeout the world starts anyway and says so; a name that is not a command of the rig the
runner runs ($HHR_RIG_COMMANDS) is not waited for."""
from __future__ import annotations

import os
import subprocess
import time

import lcm

from hhr import msgs
from hhr.process import stop_child

from conftest import program

RIG = "waitrig"


def report(lc, process: str, reporter: str | None = None, rig: str = RIG) -> None:
    m = msgs.process_status_t()
    m.utime, m.rig, m.process, m.reporter = int(time.time() * 1e6), rig, process, reporter or process
    m.host, m.state, m.message = "test", m.STATE_RUNNING, ""
    lc.publish("RIG_STATUS", m.encode())


class Bus:
    """Every RIG_STATUS and IMU on the test's bus, in the order they arrived (our own reports too)."""

    def __init__(self, url: str):
        self.lc = lcm.LCM(url)
        self.heard: list = []
        self.lc.subscribe("RIG_STATUS", lambda c, d: self.heard.append((c, msgs.process_status_t.decode(d))))
        self.lc.subscribe("IMU", lambda c, d: self.heard.append((c, None)))

    def until(self, cond, timeout_s: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if cond():
                return True
            self.lc.handle_timeout(50)
        return cond()

    def sim_says(self, text: str) -> bool:
        return any(c == "RIG_STATUS" and m.process == "sim" and text in m.message for c, m in self.heard)

    def imu(self) -> int:
        return sum(c == "IMU" for c, _ in self.heard)

    def sim_counters(self) -> dict[str, int]:
        st = [m for c, m in self.heard if c == "RIG_STATUS" and m.process == "sim"]
        return dict(zip(st[-1].counter_name, st[-1].counter_value)) if st else {}


def start_sim(url: str, *extra: str, rig_commands: str | None = None) -> subprocess.Popen:
    env = dict(os.environ, LCM_DEFAULT_URL=url, HHR_RIG=RIG, HHR_PROCESS="sim")
    env.pop("HHR_RIG_COMMANDS", None)
    if rig_commands is not None:
        env["HHR_RIG_COMMANDS"] = rig_commands
    return subprocess.Popen([program("hhr-sim"), "--config", "config/sim/world.toml", "--speed", "0",
                             "--duration", "0.5", "--quiet", *extra], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def finish(sim: subprocess.Popen, bus: Bus) -> str:
    try:
        assert bus.until(lambda: sim.poll() is not None, 120), "hhr-sim did not finish"
        bus.lc.handle_timeout(200)
        while bus.lc.handle_timeout(100) > 0:
            pass
        err = sim.stderr.read()
    finally:
        stop_child(sim)
    assert sim.returncode == 0, err
    return err


def test_the_clock_starts_after_the_named_processes_have_reported(lcm_url, repo):
    bus = Bus(lcm_url)
    sim = start_sim(lcm_url, "--wait-for", "logger,viewer")
    try:
        assert bus.until(lambda: bus.sim_says("waiting for logger, viewer")), bus.heard[-5:]
        # the runner's report on the viewer, a viewer of another rig, and the logger itself
        report(bus.lc, "viewer", reporter="runner")
        report(bus.lc, "viewer", rig="another-rig")
        report(bus.lc, "logger")
        assert bus.until(lambda: bus.sim_says("waiting for viewer")), [m.message for _, m in bus.heard if m]
        assert bus.imu() == 0, "the world started before the viewer reported"
        n_before = len(bus.heard)
        report(bus.lc, "viewer")
        assert bus.until(lambda: bus.imu() > 0), "the world did not start once the viewer had reported"
    except BaseException:
        stop_child(sim)
        raise
    err = finish(sim, bus)
    first_imu = next(i for i, (c, _) in enumerate(bus.heard) if c == "IMU")
    ours = next(i for i, (c, m) in enumerate(bus.heard) if i >= n_before and c == "RIG_STATUS"
                and m.process == "viewer" and m.reporter == "viewer" and m.rig == RIG)
    assert ours < first_imu, "an IMU sample came before the viewer's report"
    assert "waiting for logger, viewer" in err and "logger, viewer reported after" in err, err
    assert bus.sim_counters()["wait_timeout"] == 0


def test_on_timeout_it_starts_anyway_and_says_so(lcm_url, repo):
    bus = Bus(lcm_url)
    sim = start_sim(lcm_url, "--wait-for", "viewer", "--wait-timeout", "2")
    err = finish(sim, bus)
    assert "TIMEOUT: no RIG_STATUS from viewer in 2 s; starting without it" in err, err
    assert bus.imu() > 0
    assert bus.sim_counters()["wait_timeout"] == 1
    last = [m for c, m in bus.heard if c == "RIG_STATUS" and m.process == "sim"][-1]
    assert "started without viewer" in last.message, last.message


def test_a_process_that_is_not_a_command_of_the_rig_is_not_waited_for(lcm_url, repo):
    """As when a test runs some commands of a rig (the runner's $HHR_RIG_COMMANDS): no wait, no timeout."""
    bus = Bus(lcm_url)
    sim = start_sim(lcm_url, "--wait-for", "logger,viewer", rig_commands="sim,eskf")
    err = finish(sim, bus)
    assert "not waiting for logger, viewer: not a command of this rig" in err, err
    assert "TIMEOUT" not in err and "waiting for" not in err.replace("not waiting for", ""), err
    assert bus.imu() > 0


def test_bad_wait_timeout_is_refused(lcm_url, repo):
    p = subprocess.run([program("hhr-sim"), "--wait-for", "viewer", "--wait-timeout", "-1"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "hhr-sim: --wait-timeout must be >= 0" in p.stderr, p.stderr


def test_the_logger_and_the_viewer_listen_once_they_have_reported(lcm_url, repo, tmp_path):
    """What --wait-for relies on (docs/architecture.md, Processes): a process's first RIG_STATUS
    comes only after it has subscribed to its inputs. A message published as soon as the test
    hears the logger's first report is recorded; one published as soon as it hears the viewer's
    (started after that) reaches the viewer and the logger; the viewer's first report lists every
    channel of its config as ``sub:``."""
    from hhr.config import load as load_config
    from hhr.viewer.process import ViewerConfig
    bus = Bus(lcm_url)
    env = {k: v for k, v in os.environ.items() if k not in ("HHR_PROCESS", "HHR_RIG")}
    env["LCM_DEFAULT_URL"] = lcm_url
    log = tmp_path / "bus.lcmlog"
    argv = {"hhr-logger": [program("hhr-logger"), str(log)],
            "hhr-viewer": [program("hhr-viewer"), "--config", "config/viewer.toml", "--port=0"]}
    procs: dict[str, subprocess.Popen] = {}
    sent = []
    try:
        for prog, name in (("hhr-logger", "hhr-logger"), ("hhr-viewer", "viewer")):   # RIG_STATUS process names
            # one after the other: the viewer starts after the message sent to the logger
            procs[prog] = subprocess.Popen(argv[prog], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                           text=True)
            def first(name=name):
                return next((m for c, m in bus.heard if c == "RIG_STATUS" and m.process == name), None)
            assert bus.until(lambda: first() is not None or procs[prog].poll() is not None), name
            assert first() is not None, procs[prog].stderr.read()
            m = msgs.state2_t()
            m.utime = 1000 + len(sent)
            bus.lc.publish("STATE_ROBOT", m.encode())
            sent.append(m.utime)
            if name == "viewer":
                names = set(first().counter_name)
                want = {f"sub:{ch}" for ch in load_config(ViewerConfig, repo / "config" / "viewer.toml").channels}
                assert want <= names, sorted(want - names)

        def viewer_got() -> int:
            st = [m for c, m in bus.heard if c == "RIG_STATUS" and m.process == "viewer"]
            return dict(zip(st[-1].counter_name, st[-1].counter_value)).get("in:STATE_ROBOT", 0)
        assert bus.until(lambda: viewer_got() >= 1), "the viewer did not get the message sent after its first report"
        assert viewer_got() == 1
    finally:
        for p in procs.values():
            stop_child(p)
    recorded = [msgs.state2_t.decode(ev.data).utime for ev in lcm.EventLog(str(log)) if ev.channel == "STATE_ROBOT"]
    assert recorded == sent, (sent, recorded)


def test_a_viewer_that_cannot_listen_does_not_hold_the_world(lcm_url, repo):
    """A second rig on one machine: the viewer's port is taken, so hhr-viewer exits with an error.
    Its last RIG_STATUS says FAILED and why, and the world, which would wait 60 s for its report,
    starts at once without it and says so (before, it stood still for the whole timeout)."""
    import socket
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    bus = Bus(lcm_url)
    env = dict(os.environ, LCM_DEFAULT_URL=lcm_url, HHR_RIG=RIG, HHR_PROCESS="viewer")
    env.pop("HHR_RIG_COMMANDS", None)
    sim = start_sim(lcm_url, "--wait-for", "viewer", "--wait-timeout", "60")
    viewer = None
    try:
        assert bus.until(lambda: bus.sim_says("waiting for viewer")), bus.heard[-5:]
        t0 = time.monotonic()
        viewer = subprocess.run([program("hhr-viewer"), "--config", "config/viewer.toml", "--host", "127.0.0.1",
                                 f"--port={port}"], env=env, capture_output=True, text=True, timeout=60)
        assert viewer.returncode == 2 and "cannot listen on 127.0.0.1" in viewer.stderr, viewer.stderr
        assert bus.until(lambda: bus.imu() > 0, 30), "the world still waits for a viewer that has exited"
        started_after_s = time.monotonic() - t0
    except BaseException:
        stop_child(sim)
        raise
    finally:
        taken.close()
    err = finish(sim, bus)
    assert started_after_s < 30
    ours = [m for c, m in bus.heard if c == "RIG_STATUS" and m.process == "viewer"]
    assert ours and ours[-1].state == msgs.process_status_t.STATE_FAILED and "cannot listen" in ours[-1].message
    assert "viewer failed: cannot listen on 127.0.0.1" in err and "TIMEOUT" not in err, err
    assert bus.sim_counters()["wait_failed"] == 1 and bus.sim_counters()["wait_timeout"] == 0
    last = [m for c, m in bus.heard if c == "RIG_STATUS" and m.process == "sim"][-1]
    assert "started without viewer (cannot listen" in last.message, last.message
