"""The procman grammar: what the sheriff accepts parses; what it refuses is
refused with file:line:col."""
from __future__ import annotations

import dataclasses

import pytest

from hhr.rig import ProcmanConfigError, dump, load, parse, with_args

GOOD = '''
# a comment
cmd "top" { exec = "sleep 100"; deputy = "localhost"; }
group "sensors" {
    cmd "imu" {
        exec = "FOO=1 imu-driver --rate 1000";
        deputy = "robot";
        auto_respawn = "true";
        stop_signal = 15;
        stop_time_allowed = 3;
    }
    group "cams" {
        cmd "cam" { exec = "cam \\"quoted arg\\""; deputy = "desk"; }
    }
}
script "go" {
    start cmd "top" wait "running";
    wait ms 250;
    start group "sensors";
    wait group "sensors" status "running";
    stop everything wait "stopped";
    restart group "sensors/cams";
    run_script "other";
}
script "other" { stop cmd "top"; }
'''


def test_parses_commands_groups_and_scripts():
    dut = parse(GOOD, "good.procman")
    ids = [c.id for c in dut.commands]
    assert ids == ["top", "imu", "cam"]
    imu = dut.command("imu")
    assert imu.group == "sensors" and imu.auto_respawn and imu.stop_signal == 15 and imu.stop_time_allowed == 3
    assert dut.command("cam").group == "sensors/cams"
    assert dut.command("cam").exec == 'cam "quoted arg"'
    top = dut.command("top")
    assert top.stop_signal == 2 and not top.auto_respawn  # the sheriff's defaults
    assert dut.groups == {"sensors", "sensors/cams"}
    kinds = [(a.kind, a.ident_type, a.ident, a.wait) for a in dut.scripts["go"].actions]
    assert kinds[0] == ("start", "cmd", "top", "running")
    assert kinds[1][0] == "wait_ms" and dut.scripts["go"].actions[1].ms == 250
    assert kinds[3] == ("wait_status", "group", "sensors", "running")
    assert kinds[4] == ("stop", "everything", "", "stopped")
    assert kinds[6] == ("run_script", "script", "other", None)
    assert [c.id for c in dut.select("group", "sensors")] == ["imu", "cam"]


@pytest.mark.parametrize("text,where,what", [
    ('cmd "a" { exec = "x"; deputy = "h" }', (1, 36), "expected ';'"),
    ('cmd "a" { exec = "x"; host = "h"; }', (1, 23), "unknown command attribute"),
    ('cmd "a" { exec = "x"; stop_signal = "15"; }', (1, 37), "unquoted integer"),
    ('cmd "a" { exec = "x"; stop_signal = 0; }', (1, 37), "at least 1"),
    ('cmd "a" { deputy = "h"; }', (1, 1), "no exec"),
    ('cmd "a" { exec = "x"; }', (1, 1), "no deputy"),
    ('cmd { exec = "x"; deputy = "h"; }', (1, 1), "has no id"),
    ('cmd "a" { exec = ""; deputy = "h"; }', (1, 1), "no exec"),
    ('cmd "a" { exec = "x"; deputy = "h"; }\nscript "s" { run_script "t"; }\nscript "t" { run_script "s"; }',
     (3, 14), "infinite loop: s -> t -> s"),
    ('cmd "a" { exec = "x"; deputy = "h"; }\nscript "s" { start cmd "a"; run_script "s"; }', (2, 29),
     "infinite loop: s -> s"),
    ('\n\n  group "g/h" { }', (3, 9), "'/' is not allowed"),
    ('cmd "a" { exec = "x; }', (1, 18), "unterminated string"),
    ('cmd "a" { exec = "x"; deputy = "h"; }\ncmd "a" { exec = "y"; deputy = "h"; }', (2, 1), "also defined on line 1"),
    ('script "s" { start cmd "nope"; }', (1, 14), "no command 'nope'"),
    ('script "s" { wait ms "5"; }', (1, 22), "delay in milliseconds"),
    ('script "s" { run_script "t"; }', (1, 14), "no script 't'"),
    ('cmd "a" { exec = "x"; deputy = "h"; } @', (1, 39), "invalid character"),
    ('process "a" { }', (1, 1), "expected one of cmd, group, script"),
    ('group "g" { cmd "a" { exec = "x"; deputy = "h"; }', (1, 50), "expected '}'"),
])
def test_rejects_with_location(text, where, what):
    with pytest.raises(ProcmanConfigError) as e:
        parse(text, "bad.procman")
    assert (e.value.line, e.value.col) == where, str(e.value)
    assert what in str(e.value)
    assert str(e.value).startswith(f"bad.procman:{where[0]}:{where[1]}: ")


def test_procmans_decisions_on_odd_configs():
    dut = parse('''
        group "g" {
            cmd "a" { exec = "x"; deputy = "h"; group = "other"; auto_respawn = "TRUE"; }
            cmd "b" { exec = "first"; exec = "second"; deputy = "h"; auto_respawn = "Yes"; }
            cmd "c" { exec = "x"; deputy = "h"; auto_respawn = "on"; }
        }''', "odd.procman")
    a, b, c = dut.commands
    assert a.group == "g"                        # group = "..." inside a cmd is ignored
    assert a.auto_respawn and b.auto_respawn     # "true"/"yes" in any case
    assert not c.auto_respawn                    # anything else is false
    assert b.exec == "second"                    # a repeated attribute: the last wins
    text = "\n".join(dut.warnings)
    assert "group = 'other' is ignored" in text and "exec given twice" in text and "'on' means false" in text


def test_dump_round_trips_and_with_args_appends():
    dut = parse(GOOD, "good.procman")
    again = parse(dump(dut), "again.procman")
    assert again.commands == [dataclasses.replace(c, line=again.command(c.id).line) for c in dut.commands]
    assert [(a.kind, a.ident_type, a.ident, a.wait, a.ms) for a in again.scripts["go"].actions] == \
        [(a.kind, a.ident_type, a.ident, a.wait, a.ms) for a in dut.scripts["go"].actions]
    more = with_args(dut, {"cam": "--set 'task.phrase=\"Two Words\"'"})
    assert more.command("cam").exec == 'cam "quoted arg" --set \'task.phrase="Two Words"\''
    assert dut.command("cam").exec == 'cam "quoted arg"'     # the loaded config is untouched
    assert parse(dump(more)).command("cam").exec == more.command("cam").exec
    with pytest.raises(KeyError, match="no command 'nope'"):
        with_args(dut, {"nope": "--x"})
    # procman's deputy drops a final one-character word: refused, not lost at run time
    with pytest.raises(ValueError, match="one-character word '0'"):
        with_args(dut, {"cam": "--port 0"})
    assert with_args(dut, {"cam": "--port=0"}).command("cam").exec.endswith("--port=0")


def test_every_committed_config_loads_and_runs_unchanged_under_procman(repo):
    from hhr.rig import check_config
    configs = sorted((repo / "procman").glob("*.procman"))
    assert configs, "no procman configs committed"
    for path in configs:
        cfg = load(path)
        assert cfg.commands, path
        assert not cfg.warnings, cfg.warnings
        problems = [p for p in check_config(cfg) if "not found on PATH" not in p]
        assert not problems, "\n".join(problems)


def test_missing_file():
    with pytest.raises(ProcmanConfigError, match="cannot read"):
        load("/nonexistent/x.procman")


def test_the_lab_rig_is_the_sim_rig_placed_on_two_deputies(repo):
    """drawing-lab.procman may differ from drawing-sim.procman only in where commands
    run, its name (in HHR_RIG and the logger's --rig), the IK's target timeout and a planner that respawns and stays
    (a lab's run), so the two cannot drift apart."""
    sim, lab = load(repo / "procman/drawing-sim.procman"), load(repo / "procman/drawing-lab.procman")
    assert [c.id for c in lab.commands] == [c.id for c in sim.commands]
    assert {c.deputy for c in lab.commands} == {"robot", "desk"}
    for s, l in zip(sim.commands, lab.commands):
        want = s.exec.replace("HHR_RIG=drawing-sim", "HHR_RIG=drawing-lab").replace(
            "--rig procman/drawing-sim.procman", "--rig procman/drawing-lab.procman")   # the logger's manifest
        if s.id == "ik":
            want += " --set process.target_timeout_s=0.5"
        if s.id == "planner":
            want = want.replace(" --exit-when-done", "")
            assert l.auto_respawn and not s.auto_respawn
            l = dataclasses.replace(l, auto_respawn=False)
        assert l.exec == want, s.id
        assert dataclasses.replace(l, exec=s.exec, deputy=s.deputy, line=s.line) == s
    assert [(a.kind, a.ident, a.wait, a.ms) for a in lab.scripts["start"].actions] == \
        [(a.kind, a.ident, a.wait, a.ms) for a in sim.scripts["start"].actions]
