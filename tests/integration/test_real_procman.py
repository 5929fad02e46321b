"""hhr rig run against the real procman (sheriff + deputy built from source): the
same exec strings give the same argv, and the committed rigs run unchanged under
it with nothing optional set, naming themselves, their output in the log."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time


import pytest

from hhr.rig import expand_exec, parse
from hhr import REPO_ROOT as REPO
from hhr.rig.procman import rig_env, start_sheriff, stop_sheriff
from integration.procman_util import procman_bin

PROBE = REPO / "tests" / "integration" / "argv_probe.py"

# What follows the program in each probe's exec string; the deputy's environment
# has TWO="p q", EMPTY="" and Y="y", and no UNSET_HHR_X.
CASES = {
    "unset_empty_multiword": "${UNSET_HHR_X} \\\"$TWO\\\" $TWO ${EMPTY} x${TWO}y 'a b' A=b --port 0",
    "quotes_escapes": "a\\\\ b \\\"c d\\\"e 'f g' \\\"\\\" end",
    "phrase_and_one_char_end": "--set 'task.phrase=\\\"Two Words\\\"' x",
    "malformed_vars": "${X ${1} $ $Y-z ${Y}",
    "one_char_only": "z",
}


@pytest.fixture(scope="module")
def pm():
    return procman_bin()


def _probe_config(tmp_path) -> str:
    cmds = [f'cmd "{name}" {{ exec = "PROBE={name} B=$TWO C=${{Y}}x {sys.executable} {PROBE} {rest}"; '
            f'deputy = "localhost"; }}' for name, rest in CASES.items()]
    text = "\n".join(cmds) + '\nscript "start" { start everything; }\n'
    (tmp_path / "probe.procman").write_text(text)
    return text


def test_argv_is_the_real_deputys(pm, lcm_url, tmp_path):
    text = _probe_config(tmp_path)
    (tmp_path / "out").mkdir()
    env = rig_env(lcm_url, tmp_path, PROBE_DIR=str(tmp_path / "out"), TWO="p q", EMPTY="", Y="y")
    sheriff = start_sheriff(tmp_path / "probe.procman", env, log=tmp_path / "sheriff.log")
    try:
        deadline = time.monotonic() + 240
        while len(list((tmp_path / "out").glob("*.json"))) < len(CASES) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        stop_sheriff(sheriff, lcm_url)
    got = {p.stem: json.loads(p.read_text()) for p in (tmp_path / "out").glob("*.json")}
    assert set(got) == set(CASES), (tmp_path / "sheriff.log").read_text()
    config = parse(text)
    for name in CASES:
        argv, child_env = expand_exec(config.command(name).exec, env)
        assert argv[:2] == [sys.executable, str(PROBE)]
        assert got[name]["argv"] == argv[2:], name          # ours == the real deputy's
        assert got[name]["env"]["B"] == child_env["B"] == "$TWO"   # prefixes: not expanded
        assert got[name]["env"]["C"] == child_env["C"] == "${Y}x"
    # and what that means, spelled out once
    assert got["unset_empty_multiword"]["argv"] == ["${UNSET_HHR_X}", "p q", "p q", "", "xp qy", "a b", "A=b", "--port"]
    assert got["phrase_and_one_char_end"]["argv"] == ["--set", 'task.phrase="Two Words"']
    assert got["one_char_only"]["argv"] == []


def _self_reports(lcm_url, seconds, want: set[str]):
    """(rig, process) of every RIG_STATUS a process published about itself, and the
    STATE_ROBOT count, heard within ``seconds`` (or until ``want`` all reported)."""
    from hhr.bus import Bus
    from hhr.msgs import process_status_t, state2_t
    bus = Bus(lcm_url, name="test")
    seen, n_state = set(), [0]
    bus.subscribe("RIG_STATUS", process_status_t,
                  lambda m: seen.add((m.rig, m.process)) if m.reporter != "runner" else None)
    bus.subscribe("STATE_ROBOT", state2_t, lambda m: n_state.__setitem__(0, n_state[0] + 1))
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not (want <= {p for _, p in seen} and n_state[0] > 100):
        bus.handle(0.1)
    return seen, n_state[0]


def test_drawing_rig_runs_unchanged_under_procman_as_under_hhr_rig_run(pm, lcm_url, tmp_path, repo):
    config = repo / "procman" / "drawing-sim.procman"
    reporters = {"eskf", "ik", "planner", "sim"}
    # --- the real sheriff + deputy, nothing optional set
    run_pm = tmp_path / "procman-run"
    run_pm.mkdir()
    env = rig_env(lcm_url, run_pm, HHR_SIM_SPEED="1")
    sheriff = start_sheriff(config, env, log=tmp_path / "sheriff.log")
    try:
        seen_pm, n_pm = _self_reports(lcm_url, 240, reporters)
        status = subprocess.run([sys.executable, "-m", "hhr.cli", "rig", "status", "--wait", "2.5"], cwd=repo,
                                env=env, capture_output=True, text=True, timeout=60)
    finally:
        stop_sheriff(sheriff, lcm_url)
    assert {p for r, p in seen_pm if r == "drawing-sim"} >= reporters, (seen_pm, (tmp_path / "sheriff.log").read_text())
    assert not {p for _, p in seen_pm if p.startswith("hhr-")}, seen_pm   # no default names
    assert n_pm > 100                                                     # the estimator runs
    # hhr rig status reads the deputy's PM_INFO: every command, on deputy localhost
    assert "deputy localhost:" in status.stdout, status.stdout + status.stderr
    rows = {line.split()[1]: line.split() for line in status.stdout.splitlines()
            if line.startswith("drawing-sim ")}
    for cid in ("logger", "eskf", "ik", "planner", "sim"):
        assert rows[cid][2] == "localhost" and rows[cid][3] == "running", status.stdout
    # a command's output reaches the run folder: the logger recorded PM_OUTPUT
    out = subprocess.run([sys.executable, "-m", "hhr.cli", "log", "output", str(run_pm), "planner"], cwd=repo,
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "hhr-drawing-planner:" in out.stdout, out.stderr

    # --- replaying that log puts none of procman's orders on the bus
    from hhr.bus import Bus
    bus = Bus(lcm_url, name="test")
    heard = []
    bus.lc.subscribe("PM_.*|RIG_STATUS", lambda ch, data: heard.append(ch))
    play = subprocess.Popen([sys.executable, "-m", "hhr.cli", "log", "play", str(run_pm), "--speed", "0"],
                            cwd=repo, env=env, stderr=subprocess.PIPE, text=True)
    while play.poll() is None:
        bus.handle(0.05)
    bus.drain(0.5)
    err = play.stderr.read()
    assert play.returncode == 0, err
    assert "PM_ORDERS" in err and heard == [], (heard[:5], err)

    # --- the same config under hhr rig run: the same processes name themselves the same way
    run_ours = tmp_path / "runner-run"
    p = subprocess.Popen([sys.executable, "-m", "hhr.cli", "rig", "run", str(config), "--script", "start",
                          "--run-dir", str(run_ours), "--no-status"], cwd=repo, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        seen_ours, n_ours = _self_reports(lcm_url, 240, reporters)
    finally:
        p.send_signal(2)
        p.communicate(timeout=60)
    assert {x for x in seen_ours if x[1] in reporters} == {x for x in seen_pm if x[1] in reporters}
    assert n_ours > 100


def test_our_procman_types_have_the_real_fingerprints(pm):
    """hhr's procman_lcm declarations against the types procman's own build generated."""
    import importlib.util
    from hhr import pm  # noqa: F401 - puts our procman_lcm on the path
    real_dir = REPO / "build" / "procman" / "cmake" / "python" / "procman_lcm"
    if not real_dir.is_dir():
        pytest.skip("procman's generated Python types are not in build/procman (built elsewhere)")
    for name in ("cmd_t", "cmd_desired_t", "cmd_status_t", "deputy_info_t", "orders_t", "discovery_t", "output_t"):
        code = (real_dir / f"{name}.py").read_text()
        # nested types resolve through our package; fingerprints come from the field lists
        spec = importlib.util.spec_from_loader(f"real_{name}", loader=None)
        mod = importlib.util.module_from_spec(spec)
        exec(compile(code, str(real_dir / f"{name}.py"), "exec"), mod.__dict__)
        real = getattr(mod, name)
        mine = getattr(importlib.import_module(f"procman_lcm.{name}"), name)
        assert real._get_packed_fingerprint() == mine._get_packed_fingerprint(), name


@pytest.mark.parametrize("rig,script,extra", [
    ("sim-world", "start", {}),
    ("spray-sim", "start", {"HHR_SPRAY_MODE": "auto"}),
    ("replay", "start", {}),
])
def test_committed_rig_runs_unchanged_under_procman_with_nothing_set(pm, lcm_url, tmp_path, repo, rig, script, extra):
    """What failed before (measured): under the real deputy an unset ${HHR_*_ARGS}
    reached the programs literally; the planner exited 2, the viewer was respawned
    again and again, lcm-logplayer printed its usage. Now no command of these rigs
    exits with an error, and the replay rig plays the newest log."""
    logs = tmp_path / "logs"
    if rig == "replay":   # something to replay: a short sim-world recording
        subprocess.run([sys.executable, "-m", "hhr.cli", "rig", "run", "procman/sim-world.procman", "--script",
                        "start", "--until-exit", "sim", "--no-status"], cwd=repo, check=True, timeout=120,
                       env=dict(rig_env(lcm_url, tmp_path), HHR_LOG_ROOT=str(logs), HHR_SIM_DURATION="2"),
                       capture_output=True)
    run = tmp_path / "run"
    run.mkdir()
    env = rig_env(lcm_url, run, HHR_LOG_ROOT=str(logs), HHR_SIM_DURATION="6", **extra)
    # As root, in a network namespace of its own (LCM on its lo): the config's fixed
    # ports (the viewer's 8765) are free there whatever else this machine runs.
    from hhr.rig import netns
    lab = netns.Lab(f"hhrt{os.getpid() % 100000}", hosts=(), solo=True).up() if netns.why_not() is None else None
    sheriff = start_sheriff(repo / "procman" / f"{rig}.procman", env, script=script, log=tmp_path / "sheriff.log",
                            netns=lab.ns["solo"] if lab else None)
    try:
        deadline = time.monotonic() + 240   # a loaded machine: the sheriff alone may take 30 s to start
        want = {"sim-world": "[sim] exited", "spray-sim": "[sim] exited", "replay": "[player] exited"}[rig]
        while time.monotonic() < deadline and want not in (tmp_path / "sheriff.log").read_text():
            time.sleep(0.2)
    finally:
        stop_sheriff(sheriff, lcm_url)
        if lab:
            lab.down()
    log = (tmp_path / "sheriff.log").read_text()
    assert want in log, log[-3000:]
    log = log.split("Sheriff terminating")[0]      # what happened before the test stopped it
    bad = [line for line in log.splitlines() if "exited with status" in line or "terminated by signal" in line]
    assert not bad, "\n".join(bad)
    if rig == "replay":   # the newest log was played into the monitor, without RIG_STATUS
        heard = json.loads((run / "monitor.json").read_text())["channels"]
        assert heard["IMU"]["count"] > 1000 and "RIG_STATUS" not in heard, sorted(heard)


def test_under_procman_the_world_does_not_wait_for_a_command_the_sheriff_does_not_run(pm, lcm_url, tmp_path, repo):
    """A rig started without its viewer (the script leaves it out, as a user who starts groups by
    hand may): the world waits for the logger and the viewer, and the sheriff's PM_ORDERS say the
    viewer is never started, so the world starts once the logger has reported, not after its
    60 s timeout, and says without whom."""
    from hhr.bus import Bus
    from hhr.msgs import imu_t, process_status_t
    rig = "pmwait"
    config = tmp_path / "pmwait.procman"
    config.write_text(
        f'cmd "logger" {{ exec = "HHR_RIG={rig} HHR_PROCESS=logger hhr-logger --force ${{HHR_RUN_DIR}}/bus.lcmlog"; '
        f'deputy = "localhost"; }}\n'
        f'cmd "viewer" {{ exec = "HHR_RIG={rig} HHR_PROCESS=viewer hhr-viewer --config config/viewer.toml --port 0"; '
        f'deputy = "localhost"; }}\n'
        f'cmd "sim" {{ exec = "HHR_RIG={rig} HHR_PROCESS=sim hhr-sim --config config/sim/world.toml --speed 1 '
        f'--wait-for logger,viewer --wait-timeout 60"; deputy = "localhost"; }}\n'
        'script "start" { start cmd "logger" wait "running"; start cmd "sim"; }\n')
    run = tmp_path / "run"
    run.mkdir()
    bus = Bus(lcm_url, name="test")
    sim_status, n_imu = [], [0]
    bus.subscribe("RIG_STATUS", process_status_t,
                  lambda m: sim_status.append(m) if m.process == "sim" and m.reporter == "sim" else None)
    bus.subscribe("IMU", imu_t, lambda m: n_imu.__setitem__(0, n_imu[0] + 1))
    sheriff = start_sheriff(config, rig_env(lcm_url, run), log=tmp_path / "sheriff.log")
    try:
        t0 = time.monotonic()
        deadline = t0 + 50   # under the wait's 60 s timeout, with room for a loaded machine's start
        while time.monotonic() < deadline and not (n_imu[0] > 100 and any(
                "started without viewer" in m.message for m in sim_status)):
            bus.handle(0.1)
        started_s = time.monotonic() - t0
    finally:
        stop_sheriff(sheriff, lcm_url)
    log = (tmp_path / "sheriff.log").read_text()
    assert n_imu[0] > 100, f"the world did not start within {started_s:.0f} s: {[m.message for m in sim_status][-3:]}\n{log}"
    last = [m for m in sim_status if "started without" in m.message][-1]
    assert "started without viewer (procman does not run it)" in last.message, last.message
    counters = dict(zip(last.counter_name, last.counter_value))
    assert counters["wait_not_run"] == 1 and counters["wait_timeout"] == 0, counters
