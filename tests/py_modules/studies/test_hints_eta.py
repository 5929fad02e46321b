"""Long study runs say how long, and every hint they print is a command that works."""
from __future__ import annotations

import shlex

import pytest

from hhr import cli
from hhr.commands.study import rerun_command
from hhr.studies import design, eta, session


def parses(command: str):
    words = shlex.split(command)
    assert words[0] == "./hhr"
    try:
        return cli.build_parser().parse_args(words[1:])
    except SystemExit as e:
        pytest.fail(f"the printed hint {command!r} is not a command hhr accepts (exit {e.code})")


def test_study_sim_resume_hint_is_the_same_sim_command(repo):
    args = cli.build_parser().parse_args(["study", "sim", "compliance", "--participants", "2", "--fresh",
                                          "--tasks", "t1", "--speed", "0"])
    hint = rerun_command(args)
    back = parses(hint)
    assert back.study_command == "sim" and back.participants == 2 and back.tasks == "t1" and back.speed == 0
    assert not back.fresh            # continuing must not delete what was done


def test_session_resume_hint_parses(repo):
    st = design.load(repo / "config/studies/compliance.toml")
    s = session.Session(st, 1, simulate=True)
    back = parses(s.resume_hint)
    assert back.study_command == "run" and back.participant == 1 and back.resume and back.simulate


def test_estimate_before_start_and_time_left_after_each_trial(repo):
    st = session.restrict(design.load(repo / "config/studies/spray-assistance.toml"), None, 6)
    todo = [(p, t) for p in range(2) for t in st.plan(p)]
    lines: list[str] = []
    prog = eta.Progress(st, todo, speed=1.0, echo=lines.append)
    prog.start()
    # 2 participants x 9 trials of 90 s at x1, plus the per-trial overhead
    expected = len(todo) * (90 + eta.OVERHEAD_S)
    assert f"{len(todo)} trials" in lines[0] and eta.fmt_duration(expected) in lines[0]
    prog.trial_done(0, todo[0][1].index, 95.0)
    assert f"1/{len(todo)} trials done" in lines[1] and eta.fmt_duration(expected - 96) in lines[1]


def test_drawing_estimate_uses_the_thesis_finish_times(repo):
    st = design.load(repo / "config/studies/drawing-control.toml")
    t = st.plan(0)[0]
    ref = [v for k, v in st.thesis["mean"]["finish_time_s"].items() if design.matches(t.condition.label, k)][0]
    assert eta.expected_sim_s(st, t) == ref


def test_study_run_resume_hint_keeps_the_options(repo):
    from hhr.commands.study import run_resume_command
    args = cli.build_parser().parse_args(["study", "run", "compliance", "--participant", "1", "--tasks", "t1",
                                          "--participants", "2", "--simulate", "--speed", "0"])
    back = parses(run_resume_command(args))
    assert back.resume and back.simulate and back.tasks == "t1" and back.participants == 2 and back.participant == 1
