"""hhr.process, the skeleton of every Python main: options, exit codes, the stop flag, the
drain-newest loop and its error handling; on LCM's in-process bus (``memq://``), no multicast."""
from __future__ import annotations

import subprocess
import sys

import pytest

from hhr import msgs, process
from hhr.bus import Bus
from hhr.config import ConfigError


def state(utime: int, pos=(0.0, 0.0, 0.0)) -> msgs.state2_t:
    m = msgs.state2_t()
    m.utime, m.pos, m.quat, m.status = utime, list(pos), [1.0, 0.0, 0.0, 0.0], msgs.state2_t.STATUS_OK
    return m


def test_common_options():
    ap = process.parser("dut", "a program", config_default="c.toml", set_example="a.b=1")
    a = ap.parse_args(["--set", "a.b=1", "--set", "c=2", "--lcm-url", "memq://"])
    assert (a.config, a.set, a.lcm_url) == ("c.toml", ["a.b=1", "c=2"], "memq://")
    a = process.parser("dut", config=False, bus=False).parse_args([])
    assert not hasattr(a, "config") and not hasattr(a, "lcm_url")


def test_exit_codes_config_error_2_bus_error_1(capsys):
    def run_config(proc, args):
        raise ConfigError("x.toml: missing required key 'y'")

    def run_bus(proc, args):
        proc.open_bus("nosuchprovider://")
        return 0

    ap = process.parser("dut")
    assert process.main("dut", ap, run_config, []) == process.EXIT_CONFIG_ERROR == 2
    assert "dut: x.toml: missing required key 'y'" in capsys.readouterr().err
    assert process.main("dut", ap, run_bus, []) == process.EXIT_BUS_ERROR == 1
    assert "dut: cannot open LCM bus 'nosuchprovider://'" in capsys.readouterr().err


def test_drain_newest_steps_once_on_the_newest_and_counts_the_rest():
    """Five states waiting: all are handled, the work runs once, on the last."""
    bus = Bus(process.MEMQ_URL)
    proc = process.Process("dut", bus)
    status = proc.status(bus)
    newest = process.Newest(msgs.state2_t, status.counters, "superseded")
    bus.subscribe("STATE", msgs.state2_t, newest.put)
    stepped = []
    for t in range(1, 6):
        bus.publish("STATE", state(t))
    assert proc.step(bus, 1.0, after_drain=lambda: stepped.append(newest.take().utime))
    assert stepped == [5] and status.counters["superseded"] == 4
    assert newest.take() is None
    assert not proc.step(bus, 0.0, after_drain=lambda: stepped.append(0))   # nothing waiting: no work


def test_a_handler_that_raises_is_counted_and_the_loop_goes_on(capsys):
    bus = Bus(process.MEMQ_URL)
    proc = process.Process("dut", bus)
    status = proc.status(bus)
    seen = []

    def handler(m):
        seen.append(m.utime)
        if m.utime == 2:
            raise ZeroDivisionError("bad input")
    bus.subscribe("STATE", msgs.state2_t, handler)
    for t in (1, 2, 3):
        bus.publish("STATE", state(t))
    assert proc.run(bus, status, until=lambda: len(seen) == 3) == 0
    assert status.counters["errors"] == 1 and "ZeroDivisionError: bad input" in status.message
    assert "Traceback" in capsys.readouterr().err       # where it was, the first time
    bus.publish("STATE", state(2))
    assert proc.run(bus, status, errors="exit") == process.EXIT_BUS_ERROR


def test_sigterm_stops_a_main_cleanly(repo):
    """A real program's loop ends with exit 0 on SIGTERM (its stop flag, not an exception)."""
    from conftest import read_until
    p = subprocess.Popen([sys.executable, "-m", "hhr.bridges.joint_merge", "--lcm-url", process.MEMQ_URL,
                          "--config", "config/robots/five_axis_joints.toml"],
                         cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        read_until(p.stdout, "hhr-joint-merge:", 60)     # said after the bus is open and the handlers set
        p.terminate()
        assert p.wait(timeout=30) == 0, p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_stop_child_asks_first_and_kills_a_child_that_does_not_listen():
    """stop_child: SIGTERM, a wait, then SIGKILL; always reaped. A child that ends on SIGTERM ends by it
    (what it had to say is said); one that ignores it is killed once the wait is over."""
    import signal
    from conftest import read_until
    listens = subprocess.Popen([sys.executable, "-c", "import signal, sys, time\n"
                                "signal.signal(signal.SIGTERM, lambda *_: (print('bye', flush=True), sys.exit(3)))\n"
                                "print('up', flush=True)\ntime.sleep(600)"], stdout=subprocess.PIPE, text=True)
    deaf = subprocess.Popen([sys.executable, "-c", "import signal, time\n"
                             "signal.signal(signal.SIGTERM, signal.SIG_IGN)\nprint('up', flush=True)\ntime.sleep(600)"],
                            stdout=subprocess.PIPE, text=True)
    try:
        read_until(listens.stdout, "up", 60)
        read_until(deaf.stdout, "up", 60)
        assert process.stop_child(listens) == 3 and listens.stdout.read() == "bye\n"
        assert process.stop_child(deaf, wait_s=0.5) == -signal.SIGKILL
        assert process.stop_child(deaf) == -signal.SIGKILL        # already ended: only reaped
    finally:
        for p in (listens, deaf):
            if p.poll() is None:
                p.kill()
                p.wait()


def test_stop_children_asks_them_all_before_waiting_for_any(tmp_path):
    """Two children that each end on SIGTERM only once the other has had its SIGTERM too (each
    writes a file on it and waits for the other's): both end by themselves only if every child is
    asked before any is waited for (one by one, the first waits for the second until killed)."""
    from conftest import read_until
    code = ("import os, signal, sys, time\nme, other = sys.argv[1:]\n"
            "def on_term(*_):\n    open(me, 'w').close()\n    end = time.monotonic() + 60\n"
            "    while not os.path.exists(other) and time.monotonic() < end:\n        time.sleep(0.01)\n"
            "    sys.exit(0 if os.path.exists(other) else 5)\n"
            "signal.signal(signal.SIGTERM, on_term)\nprint('up', flush=True)\ntime.sleep(600)")
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    kids = [subprocess.Popen([sys.executable, "-c", code, x, y], stdout=subprocess.PIPE, text=True)
            for x, y in ((a, b), (b, a))]
    try:
        for k in kids:
            read_until(k.stdout, "up", 60)
        assert process.stop_children(kids, wait_s=30) == [0, 0]
    finally:
        for k in kids:
            if k.poll() is None:
                k.kill()
                k.wait()


@pytest.mark.parametrize("module", ["hhr.spray.paint_process", "hhr.drawing.process", "hhr.sim.process",
                                    "hhr.ar.process", "hhr.bridges.joint_merge"])
def test_every_main_says_what_is_wrong_with_its_config_and_exits_2(module):
    p = subprocess.run([sys.executable, "-m", module, "--set", "no_such_key_hhr=1", "--lcm-url", "memq://"],
                       capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert p.returncode == 2, p.stderr
    assert "no_such_key_hhr" in p.stderr


def test_stop_group_ends_the_childs_whole_group():
    """stop_group: the signal goes to the child's process group, so a grandchild it started ends with it;
    a group that ignores it is killed once the wait is over."""
    import os
    import signal
    import time

    import psutil
    from conftest import read_until

    def gone(pid: int) -> bool:   # ended (a zombie left for whoever inherits it counts as ended)
        try:
            return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return True

    code = ("import subprocess, sys, time\n"
            "g = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'])\n"
            "print(g.pid, flush=True)\ntime.sleep(600)")
    for ignore in (False, True):
        pre = "import signal; signal.signal(signal.SIGTERM, signal.SIG_IGN)\n" if ignore else ""
        p = subprocess.Popen([sys.executable, "-c", pre + code], stdout=subprocess.PIPE, text=True,
                             start_new_session=True)
        try:
            grandchild = int(read_until(p.stdout, "", 60)[-1])
            rc = process.stop_group(p, signal.SIGTERM, wait_s=0.5 if ignore else 30)
            assert rc == (-signal.SIGKILL if ignore else -signal.SIGTERM)
            end = time.monotonic() + 30
            while not gone(grandchild) and time.monotonic() < end:
                time.sleep(0.05)
            assert gone(grandchild), f"grandchild {grandchild} outlived its group's stop (ignore={ignore})"
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
