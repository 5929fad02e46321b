"""The rig runner with real child processes (small shell commands)."""
from __future__ import annotations

import signal
import subprocess
import sys
import time


from hhr.rig import Runner, expand_exec, parse
from hhr.rig.runner import dropped_final_word, next_backoff_ms, separate_args


def make(tmp_path, text, **kw):
    cfg = parse(text, str(tmp_path / "t.procman"))
    lines: list[str] = []
    return Runner(cfg, tmp_path, echo=lines.append, **kw), lines


def test_expand_exec_like_procmans_deputy():
    # split first, then expand each word from the deputy's environment; NAME=value
    # prefixes are the child's environment, not expanded and not used for expansion
    args, env = expand_exec('A=1 B=$A-x prog --a=$A "${B} y" $UNSET $TWO "$TWO" ${E} x${TWO}y end',
                            {"TWO": "p q", "E": ""})
    assert args == ["prog", "--a=$A", "${B} y", "$UNSET", "p q", "p q", "", "xp qy", "end"]
    assert env["A"] == "1" and env["B"] == "$A-x"


def test_exec_words_like_procmans_arg_separator():
    assert separate_args('a\\ b "c d"e \'f g\' "" tail') == ["a b", "c de", "f g", "", "tail"]
    # procman's bug: a final one-character word is dropped (not with a trailing space or quotes)
    assert separate_args("prog --port 0") == ["prog", "--port"]
    assert dropped_final_word("prog --port 0") == "0"
    assert separate_args("prog --port 0 ") == ["prog", "--port", "0"]
    assert separate_args('prog --port "0"') == ["prog", "--port", "0"]
    assert dropped_final_word("prog --port=0") is None and dropped_final_word('prog "0"') is None
    # malformed or unset variables stay as written
    assert expand_exec("p ${X $ ${1} $Y-z ${Y}", {"Y": "y"})[0] == ["p", "${X", "$", "${1}", "y-z", "y"]


def test_respawn_backoff_is_the_deputys():
    assert next_backoff_ms(10, None) == 10              # first start
    assert [next_backoff_ms(b, 5) for b in (10, 20, 640, 1000)] == [20, 40, 1000, 1000]
    assert next_backoff_ms(1000, 2500) == 250           # a run of 2.5 s halves it twice
    assert next_backoff_ms(20, 60_000) == 10


def test_one_character_final_word_warns(tmp_path):
    dut, lines = make(tmp_path, 'cmd "w" { deputy = "localhost"; exec = "sh -c \'echo $0\' x"; }')
    dut.run(until_exit="w", tick_s=0.02)
    assert any("drops the final one-character word 'x'" in line for line in lines), lines


def test_output_goes_to_the_run_folder_and_for_stops(tmp_path):
    dut, _ = make(tmp_path, 'cmd "echo" { deputy = "localhost"; exec = "sh -c \'echo hello; echo oops >&2; sleep 30\'"; }')
    t0 = time.monotonic()
    rc = dut.run(for_s=0.8, tick_s=0.05)
    assert rc == 0
    assert 0.8 <= time.monotonic() - t0 < 10
    assert (tmp_path / "echo.stdout").read_text() == "hello\n"
    assert (tmp_path / "echo.stderr").read_text() == "oops\n"
    assert dut.procs["echo"].state == "stopped"


def test_environment_names_the_run(tmp_path):
    dut, _ = make(tmp_path, 'cmd "env" { deputy = "localhost"; exec = "sh -c \'echo $HHR_RUN_DIR $HHR_RIG $HHR_PROCESS\'"; }')
    dut.run(until_exit="env", tick_s=0.02)
    assert (tmp_path / "env.stdout").read_text().split() == [str(tmp_path), "t", "env"]


def test_respawn_counts_restarts_and_backs_off_to_a_second(tmp_path):
    dut, lines = make(tmp_path, 'cmd "flaky" { deputy = "localhost"; exec = "sh -c \'exit 3\'"; auto_respawn = "true"; }')
    dut.begin()
    deadline = time.monotonic() + 60
    seen = [dut.procs["flaky"].respawn_backoff_ms]
    while dut.procs["flaky"].restarts < 9 and time.monotonic() < deadline:
        n = dut.procs["flaky"].restarts
        dut.step()
        if dut.procs["flaky"].restarts != n:
            seen.append(dut.procs["flaky"].respawn_backoff_ms)
        time.sleep(0.002)
    dut.stop_all()
    p = dut.procs["flaky"]
    assert p.restarts >= 9
    # each start less than 1 s after the previous doubles the delay from 10 ms up to
    # 1 s; a start a full second after the previous halves it again (the deputy's rule)
    assert seen[:8] == [10, 20, 40, 80, 160, 320, 640, 1000], seen
    assert seen[8] == 500, seen
    assert any("exited with code 3" in line for line in lines)
    assert (tmp_path / "flaky.stdout").exists()


def test_exec_not_found_fails_that_command_not_the_runner(tmp_path):
    dut, lines = make(tmp_path, '''
        cmd "ghost" { deputy = "localhost"; exec = "no-such-program-hhr --x"; }
        cmd "ok" { deputy = "localhost"; exec = "sleep 30"; }''')
    rc = dut.run(for_s=0.5, tick_s=0.02)
    assert rc == 1
    assert dut.procs["ghost"].state == "failed"
    assert "cannot start 'no-such-program-hhr'" in dut.procs["ghost"].message
    assert any("FAILED" in line for line in lines)
    assert dut.procs["ok"].state == "stopped"  # it ran and was stopped cleanly


def test_stop_signal_then_sigkill_after_allowed_time(tmp_path):
    # ignores SIGTERM: must be killed after stop_time_allowed
    dut, lines = make(tmp_path, '''cmd "stubborn" {
        deputy = "localhost"; exec = "sh -c 'trap \\"\\" TERM; echo up; while true; do sleep 0.05; done'";
        stop_signal = 15; stop_time_allowed = 1; }''')
    t0 = time.monotonic()
    dut.run(for_s=0.5, tick_s=0.02)
    took = time.monotonic() - t0
    assert took >= 1.4  # 0.5 s run + 1 s allowed before SIGKILL
    assert any("killed" in line for line in lines)
    assert dut.procs["stubborn"].exit_code == -signal.SIGKILL


def test_stop_order_is_reverse_of_start(tmp_path):
    dut, lines = make(tmp_path, '''
        cmd "first" { deputy = "localhost"; exec = "sleep 30"; }
        cmd "second" { deputy = "localhost"; exec = "sleep 30"; }
        script "s" { start cmd "first" wait "running"; start cmd "second" wait "running"; }''')
    dut.run(script="s", for_s=0.5, tick_s=0.02)
    stops = [line.split(":")[0] for line in lines if line.endswith("stopped")]
    assert stops == ["[rig] second", "[rig] first"]


def test_script_waits_and_wait_status(tmp_path):
    dut, _ = make(tmp_path, '''
        cmd "short" { deputy = "localhost"; exec = "sleep 0.3"; }
        cmd "later" { deputy = "localhost"; exec = "sh -c 'date +%s.%N; sleep 30'"; }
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
        cmd "job" { deputy = "localhost"; exec = "sh -c 'sleep 0.2; exit 0'"; }
        cmd "bg" { deputy = "localhost"; exec = "sleep 30"; }''')
    assert dut.run(until_exit="job", tick_s=0.02) == 0
    dut2, _ = make(tmp_path / "x" if (tmp_path / "x").mkdir() is None else tmp_path,
                   'cmd "job" { deputy = "localhost"; exec = "sh -c \'exit 4\'"; }')
    assert dut2.run(until_exit="job", tick_s=0.02) == 1


def test_cli_refuses_a_bad_config_before_starting_anything(tmp_path, repo):
    bad = tmp_path / "bad.procman"
    bad.write_text('cmd "a" { deputy = "localhost"; exec = "touch %s"; }\ncmd "b" { deputy = "localhost"; exec = "x" deputy = "h"; }\n' % (tmp_path / "ran"))
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "rig", "run", str(bad), "--for", "1"],
                       capture_output=True, text=True, cwd=repo)
    assert p.returncode == 2
    assert f"{bad}:2:44: expected ';', got 'deputy'" in p.stderr
    assert not (tmp_path / "ran").exists()


def test_cli_check_warns_about_missing_programs(tmp_path, repo):
    cfg = tmp_path / "c.procman"
    cfg.write_text('cmd "a" { deputy = "localhost"; exec = "definitely-not-a-program-hhr --x"; }\n')
    p = subprocess.run([sys.executable, "-m", "hhr.cli", "rig", "run", str(cfg), "--check"],
                       capture_output=True, text=True, cwd=repo)
    assert p.returncode == 0
    assert "'definitely-not-a-program-hhr' not found on PATH" in p.stderr


def test_a_wait_on_a_group_left_empty_holds(tmp_path):
    # a study leaves commands out (studies.session.without_commands): the script's
    # waits on their now empty group must not block the rest
    import dataclasses
    cfg = parse('''
        group "scene" { cmd "scene" { deputy = "localhost"; exec = "sleep 30"; } }
        cmd "after" { deputy = "localhost"; exec = "sh -c 'echo ran; sleep 30'"; }
        script "s" { start group "scene" wait "stopped"; start cmd "after" wait "running"; }''',
                str(tmp_path / "t.procman"))
    cfg = dataclasses.replace(cfg, commands=[c for c in cfg.commands if c.id != "scene"])
    dut = Runner(cfg, tmp_path, echo=lambda s: None)
    dut.begin("s")
    deadline = time.monotonic() + 20
    while dut.procs["after"].state != "running" and time.monotonic() < deadline:
        dut.step()
        time.sleep(0.02)
    dut.stop_all()
    assert dut.procs["after"].pid > 0


def test_a_killed_runner_takes_its_commands_with_it(tmp_path, repo):
    """SIGKILL to `hhr rig run` (no chance to stop anything): its commands get SIGTERM from the
    kernel (the parent-death signal) and exit, as a deputy's children do when the deputy dies."""
    import psutil
    pid_file = tmp_path / "child.pid"
    cfg = tmp_path / "c.procman"
    cfg.write_text('cmd "a" { deputy = "localhost"; exec = "sh -c \'echo $$ > %s; exec sleep 300\'"; }\n' % pid_file)
    runner = subprocess.Popen([sys.executable, "-m", "hhr.cli", "rig", "run", str(cfg), "--run-dir", str(tmp_path / "run")],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=repo)
    deadline = time.monotonic() + 30
    while not (pid_file.exists() and pid_file.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert pid_file.exists(), runner.stderr.read() if runner.poll() is not None else "the command never started"
    child = psutil.Process(int(pid_file.read_text()))
    assert child.is_running() and child.name() == "sleep"
    runner.kill()
    runner.wait(10)

    def gone():
        try:
            return child.status() == psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return True
    deadline = time.monotonic() + 20
    while not gone() and time.monotonic() < deadline:
        time.sleep(0.05)
    alive = not gone()
    if alive:
        child.kill()
    assert not alive, "the command outlived its killed runner"
