"""A rig across two hosts on the real procman: network namespaces `robot` and
`desk` joined through a bridge, a procman deputy in each, the sheriff on desk,
procman/drawing-lab.procman (world, estimator and IK on robot; planner, viewer
and logger on desk). Then faults; what is tested is that our processes stay
safe and recover. Root only (CI is); everything stays inside the namespaces."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from hhr.process import stop_children
from hhr.rig import netns as netns_lab
from hhr import REPO_ROOT as REPO
from hhr.rig.procman import PROCMAN_BIN, kill_leftovers, rig_env, start_sheriff, stop_sheriff
from integration.procman_util import procman_bin

pytestmark = pytest.mark.skipif(netns_lab.why_not() is not None, reason=str(netns_lab.why_not()))


class Watch:
    """The last line of a lab_monitor's output."""

    def __init__(self, path):
        self.path = path

    def last(self) -> dict:
        try:
            lines = self.path.read_text().splitlines()
        except FileNotFoundError:
            return {"counts": {}, "status": {}}
        for line in reversed(lines):
            try:
                return json.loads(line)
            except ValueError:
                continue
        return {"counts": {}, "status": {}}

    def count(self, ch) -> int:
        return self.last()["counts"].get(ch, 0)

    def counter(self, proc, name) -> int:
        return self.last()["status"].get(proc, {}).get("counters", {}).get(name, 0)

    def pid(self, proc) -> int:
        return self.last()["status"].get(proc, {}).get("pid", 0)

    def until(self, pred, timeout_s=60, what=""):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if pred():
                return
            time.sleep(0.1)
        raise AssertionError(f"not within {timeout_s} s: {what}\nlast: {json.dumps(self.last())[:2000]}")

    def grows(self, ch, seconds=1.0) -> bool:
        n0 = self.count(ch)
        time.sleep(seconds)
        return self.count(ch) > n0


def solved_cmds(w: "Watch") -> int:
    """The IK's commands solved from a target (all it sent minus its holds)."""
    return w.counter("ik", "cmd_out") - sum(w.counter("ik", k) for k in ("hold_no_target", "hold_stale", "hold_invalid"))


@pytest.fixture
def lab():
    lab = netns_lab.Lab(f"hhr{os.getpid() % 100000}").up()
    try:
        yield lab
    finally:
        lab.down()


def test_drawing_rig_across_two_hosts_survives_partition_deputy_loss_and_a_crash(lab, lcm_url, tmp_path):
    procman_bin()
    # only the namespaces' own routes: lo, the lab's subnet, the multicast route
    for h in lab.hosts:
        assert not any(r.startswith("default") for r in lab.routes(h)), lab.routes(h)
    url = lcm_url.replace("ttl=0", "ttl=1")         # across hosts (docs/rigs.md)
    procs: dict[str, subprocess.Popen] = {}
    dirs = {h: tmp_path / h for h in lab.hosts}
    for d in dirs.values():
        d.mkdir()

    def deputy(host):
        env = rig_env(url, dirs[host], HHR_SIM_SPEED="1")
        log = open(tmp_path / f"deputy-{host}.log", "a")
        return subprocess.Popen(lab.argv(host, [str(PROCMAN_BIN / "procman-deputy"), "-i", host, "-u", url]),
                                cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)

    def monitor(host):
        env = rig_env(url, dirs[host])
        return subprocess.Popen(lab.argv(host, [sys.executable, "-m", "hhr.rig.lab_monitor", str(tmp_path / f"mon-{host}.jsonl"), url]),
                                cwd=REPO, env=env, start_new_session=True)

    robot, desk = Watch(tmp_path / "mon-robot.jsonl"), Watch(tmp_path / "mon-desk.jsonl")
    try:
        procs["mon-robot"], procs["mon-desk"] = monitor("robot"), monitor("desk")
        procs["dep-robot"], procs["dep-desk"] = deputy("robot"), deputy("desk")
        time.sleep(1.0)   # the deputies' 500 ms discovery
        procs["sheriff"] = start_sheriff(REPO / "procman" / "drawing-lab.procman", rig_env(url, dirs["desk"]),
                                         lone_ranger=False, log=tmp_path / "sheriff.log", netns=lab.ns["desk"])
        # --- the rig runs across the link: the planner's targets reach the IK on robot
        robot.until(lambda: robot.count("EE_TARGET") > 200 and robot.count("JOINT_CMD") > 200, 240,
                    "EE_TARGET from desk and JOINT_CMD on robot")
        desk.until(lambda: desk.count("STATE_ROBOT") > 200, 30, "the robot's state on desk")
        assert robot.last()["status"]["ik"]["rig"] == "drawing-lab"
        # --- 1. the link down for 2 s: the robot side holds (IK: no target -> hold, counted)
        hold0 = robot.counter("ik", "hold_no_target")
        lab.link("desk", False)
        t_down = time.monotonic()
        time.sleep(0.3)
        n_target = robot.count("EE_TARGET")
        time.sleep(1.7 - (time.monotonic() - t_down - 0.3))
        assert robot.count("EE_TARGET") - n_target < 5          # nothing crosses
        assert robot.grows("JOINT_CMD", 0.3)                     # the IK still commands (its hold)
        lab.link("desk", True)
        # (the IK reports once a second of bus time, which a loaded machine stretches)
        robot.until(lambda: robot.counter("ik", "hold_no_target") > hold0, 90, "the IK counted its holds")
        robot.until(lambda: robot.grows("EE_TARGET", 0.3), 30, "targets again after the link returns")
        # recovered: the IK takes targets again and solves commands from them (not holds)
        t_in, solved = robot.counter("ik", "target_in"), solved_cmds(robot)
        robot.until(lambda: robot.counter("ik", "target_in") > t_in and solved_cmds(robot) > solved, 90,
                    "the IK following targets again")
        # --- 2. the desk deputy stopped (its commands with it) and restarted
        procs["dep-desk"].send_signal(signal.SIGTERM)
        procs["dep-desk"].wait(30)
        robot.until(lambda: not robot.grows("EE_TARGET", 0.5), 30, "no planner while desk is away")
        assert robot.grows("JOINT_CMD", 0.3)                     # the robot side holds
        hold1 = robot.counter("ik", "hold_no_target")
        procs["dep-desk"] = deputy("desk")
        robot.until(lambda: robot.grows("EE_TARGET", 0.3), 90, "the planner back after the deputy restarts")
        robot.until(lambda: robot.counter("ik", "hold_no_target") > hold1, 90, "the IK counted its holds")
        solved = solved_cmds(robot)
        robot.until(lambda: solved_cmds(robot) > solved, 90, "the IK following the new planner")

        # --- 3. a process on robot killed: the deputy respawns it, the rig resumes
        ik_pid = robot.pid("ik")
        assert ik_pid > 0
        os.kill(ik_pid, signal.SIGKILL)
        robot.until(lambda: robot.pid("ik") not in (0, ik_pid), 60, "ik respawned (a new pid reporting)")
        robot.until(lambda: robot.grows("JOINT_CMD", 0.3), 30, "JOINT_CMD again")
        # and nothing on the desk side was disturbed by it: the estimator's state still crosses
        assert desk.grows("STATE_ROBOT", 0.5)
    finally:
        if "sheriff" in procs:
            stop_sheriff(procs["sheriff"], url)
        stop_children([procs[n] for n in ("dep-robot", "dep-desk") if n in procs], wait_s=30)
        stop_children([procs[n] for n in ("mon-robot", "mon-desk") if n in procs], wait_s=10)
        kill_leftovers(url)   # SIGKILL whatever of this test is left
