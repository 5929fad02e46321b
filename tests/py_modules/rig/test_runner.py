"""The rig runner with real child processes (small shell commands)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from hhr.rig import Runner, expand_exec, parse


def make(tmp_path, text, **kw):
    cfg = parse(text, str(tmp_path / "t.procman"))
    lines: list[str] = []
    return Runner(cfg, tmp_path, echo=lines.append, **kw), lines


def test_expand_exec_like_procmans_deputy():
    args, env = expand_exec('A=1 B=$A-x prog --a=$A "${B} y" $UNSET $TWO "$TWO" end', {"TWO": "p q"})
    assert args == ["prog", "--a=1", "1-x y", "p", "q", "p q", "end"]
    assert env["A"] == "1" and env["B"] == "1-x"


def test_output_goes_to_the_run_folder_and_for_stops(tmp_path):
    dut, _ = make(tmp_path, 'cmd "echo" { exec = "sh -c \'echo hello; echo oops >&2; sleep 30\'"; }')
    t0 = time.monotonic()
    rc = dut.run(for_s=0.8, tick_s=0.05)
    assert rc == 0
    assert 0.8 <= time.monotonic() - t0 < 10
    assert (tmp_path / "echo.stdout").read_text() == "hello\n"
    assert (tmp_path / "echo.stderr").read_text() == "oops\n"
    assert dut.procs["echo"].state == "stopped"


def test_environment_names_the_run(tmp_path):
    dut, _ = make(tmp_path, 'cmd "env" { exec = "sh -c \'echo $HHR_RUN_DIR $HHR_RIG $HHR_PROCESS\'"; }')
    dut.run(until_exit="env", tick_s=0.02)
    assert (tmp_path / "env.stdout").read_text().split() == [str(tmp_path), "t", "env"]


def test_respawn_counts_restarts(tmp_path, monkeypatch):
    import hhr.rig.runner as r
    monkeypatch.setattr(r, "RESPAWN_DELAY_S", 0.05)
    monkeypatch.setattr(r, "RESPAWN_DELAY_MAX_S", 0.1)
    dut, lines = make(tmp_path, 'cmd "flaky" { exec = "sh -c \'exit 3\'"; auto_respawn = "true"; }')
    dut.run(for_s=1.5, tick_s=0.02)
    p = dut.procs["flaky"]
    assert p.restarts >= 3
    assert any("exited with code 3" in line for line in lines)
    assert (tmp_path / "flaky.stdout").exists()


def test_exec_not_found_fails_that_command_not_the_runner(tmp_path):
    dut, lines = make(tmp_path, '''
        cmd "ghost" { exec = "no-such-program-hhr --x"; }
        cmd "ok" { exec = "sleep 30"; }''')
    rc = dut.run(for_s=0.5, tick_s=0.02)
    assert rc == 1
    assert dut.procs["ghost"].state == "failed"
    assert "cannot start 'no-such-program-hhr'" in dut.procs["ghost"].message
    assert any("FAILED" in line for line in lines)
    assert dut.procs["ok"].state == "stopped"  # it ran and was stopped cleanly


def test_stop_signal_then_sigkill_after_allowed_time(tmp_path):
    # ignores SIGTERM: must be killed after stop_time_allowed
    dut, lines = make(tmp_path, '''cmd "stubborn" {
        exec = "sh -c 'trap \\"\\" TERM; echo up; while true; do sleep 0.05; done'";
        stop_signal = 15; stop_time_allowed = 1; }''')
    t0 = time.monotonic()
    dut.run(for_s=0.5, tick_s=0.02)
    took = time.monotonic() - t0
    assert took >= 1.4  # 0.5 s run + 1 s allowed before SIGKILL
    assert any("killed" in line for line in lines)
    assert dut.procs["stubborn"].exit_code == -signal.SIGKILL


def test_stop_order_is_reverse_of_start(tmp_path):
    dut, lines = make(tmp_path, '''
        cmd "first" { exec = "sleep 30"; }
        cmd "second" { exec = "sleep 30"; }
        script "s" { start cmd "first" wait "running"; start cmd "second" wait "running"; }''')
    dut.run(script="s", for_s=0.5, tick_s=0.02)
    stops = [line.split(":")[0] for line in lines if line.endswith("stopped")]
    assert stops == ["[rig] second", "[rig] first"]


def test_script_waits_and_wait_status(tmp_path):
    dut, _ = make(tmp_path, '''
        cmd "short" { exec = "sleep 0.3"; }
        cmd "later" { exec = "sh -c 'date +%s.%N; sleep 30'"; }
        script "s" {
            start cmd "short" wait "running";
            wait cmd "short" status "stopped";
            wait ms 200;
            start cmd "later";
        }''')
    t0 = time.time()
    dut.run(script="s", for_s=2.0, tick_s=0.02)
    started = float((tmp_path / "later.stdout").read_text())
    assert started - t0 >= 0.5  # after short's 0.3 s and the 0.2 s wait


def test_until_exit_returns_that_commands_status(tmp_path):
    dut, _ = make(tmp_path, '''
        cmd "job" { exec = "sh -c 'sleep 0.2; exit 0'"; }
        cmd "bg" { exec = "sleep 30"; }''')
    assert dut.run(until_exit="job", tick_s=0.02) == 0
    dut2, _ = make(tmp_path / "x" if (tmp_path / "x").mkdir() is None else tmp_path,
                   'cmd "job" { exec = "sh -c \'exit 4\'"; }')
    assert dut2.run(until_exit="job", tick_s=0.02) == 1


def test_cli_refuses_a_bad_config_before_starting_anything(tmp_path, repo):
    bad = tmp_path / "bad.procman"
    bad.write_text('cmd "a" { exec = "touch %s"; }\ncmd "b" { exec = "x" deputy = "h"; }\n' % (tmp_path / "ran"))
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "rig", "run", str(bad), "--for", "1"],
                       capture_output=True, text=True, cwd=repo)
    assert p.returncode == 2
    assert f"{bad}:2:22: expected ';', got 'deputy'" in p.stderr
    assert not (tmp_path / "ran").exists()


def test_cli_check_warns_about_missing_programs(tmp_path, repo):
    cfg = tmp_path / "c.procman"
    cfg.write_text('cmd "a" { exec = "definitely-not-a-program-hhr --x"; }\n')
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "rig", "run", str(cfg), "--check"],
                       capture_output=True, text=True, cwd=repo)
    assert p.returncode == 0
    assert "'definitely-not-a-program-hhr' not found on PATH" in p.stderr
