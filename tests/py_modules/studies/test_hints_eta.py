"""Long study runs say how long, and every hint they print is a command that works."""
from __future__ import annotations

import shlex

import pytest

from hhr import cli
from hhr.commands.study import rerun_command
from hhr.studies import design, eta, session, storage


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


def _phrase_lower_bound_s(repo, phrase: str) -> float:
    """The lower bound straight from the task geometry and config/drawing.toml, not via eta."""
    import tomllib

    from hhr.drawing.task import WorkPlane, phrase_task
    cfg = tomllib.loads((repo / "config/drawing.toml").read_text())
    pl = cfg["plane"]
    task = phrase_task(phrase, cfg["task"]["cap_height_m"], plane=WorkPlane(pl["origin"], pl["ex"], pl["ey"]))
    return task.lower_bound_s(cfg["planner"]["draw_speed_mps"])


def test_drawing_estimate_is_computed_from_the_phrase_each_trial_draws(repo):
    # each trial's expected length is its own phrase's lower bound (from the planner options
    # the trial runs with) x the finish ratio, not one figure for every trial (the thesis's
    # finish-time means were 2x the simulated drawings: the first estimate was 2x off)
    st = design.load(repo / "config/studies/drawing-control.toml")
    plan = st.plan(0)
    got = {t.task.title: eta.expected_sim_s(st, t, finish_ratio=1.0) for t in plan}
    assert len(set(round(v, 6) for v in got.values())) == len(got)        # four phrases, four lengths
    for title, v in got.items():
        assert v == pytest.approx(_phrase_lower_bound_s(repo, title), rel=1e-9)
    t = plan[0]
    assert eta.expected_sim_s(st, t, finish_ratio=1.3) == pytest.approx(1.3 * got[t.task.title])
    assert eta.expected_sim_s(st, t, finish_ratio=1e6) == st.max_trial_s   # the trial's own cap


def test_estimate_grows_with_the_plan(repo):
    st = design.load(repo / "config/studies/drawing-control.toml")
    one = eta.Progress(st, [(0, t) for t in st.plan(0)], speed=0.0, echo=lambda m: None).remaining_s()
    two = eta.Progress(st, [(p, t) for p in (0, 1) for t in st.plan(p)], speed=0.0,
                       echo=lambda m: None).remaining_s()
    # the same four phrases in another order: the same work again
    assert two == pytest.approx(2 * one)
    paced = eta.Progress(st, [(0, t) for t in st.plan(0)], speed=1.0, echo=lambda m: None).remaining_s()
    assert paced > one          # at x1 the same simulated work takes longer than unpaced (assumed x2)


def test_estimate_calibrated_on_this_studys_stored_trials(repo, tmp_path):
    # stored trials measured: drawings took 1.5 x their lower bound, and 3 wall s per sim s
    st = design.load(repo / "config/studies/drawing-control.toml")
    plan = st.plan(0)
    trials = {}
    for t in plan[:2]:
        sim_s = 1.5 * eta.work_sim_s(st, t)
        wall = 3.0 * sim_s + eta.OVERHEAD_S
        trials[str(t.index)] = {"status": "done", "started_wall": 1000.0, "ended_wall": 1000.0 + wall,
                                "start_utime": 5_000_000, "stop_utime": 5_000_000 + int(sim_s * 1e6)}
    pdir = storage.participant_dir(tmp_path, st.id, 0)
    pdir.mkdir(parents=True)
    storage.write_json(pdir / "session.json", {"trials": trials})
    cal = eta.calibration(tmp_path, st, 0.0)
    assert cal["n"] == 2 and cal["finish_ratio"] == pytest.approx(1.5)
    assert cal["speed"] == pytest.approx(1 / 3, rel=0.05)
    lines = []
    prog = eta.Progress(st, [(1, t) for t in st.plan(1)], speed=0.0, root=tmp_path, echo=lines.append)
    want = sum(3.0 * 1.5 * eta.work_sim_s(st, t) + eta.OVERHEAD_S for t in st.plan(1))
    # the overhead is scaled with the rest (one scale per trial), so within a few per cent
    assert prog.remaining_s() == pytest.approx(want, rel=0.05)
    prog.start()
    assert "1.50 x its phrase's lower bound (measured)" in lines[0] and "2 earlier trials" in lines[0]
    # nothing stored: the guesses, and the line says so
    lines.clear()
    eta.Progress(st, [(1, t) for t in st.plan(1)], speed=0.0, root=tmp_path / "none", echo=lines.append).start()
    assert "assumed" in lines[0] and "refined after the first trial" in lines[0]


def test_study_run_resume_hint_keeps_the_options(repo):
    from hhr.commands.study import run_resume_command
    args = cli.build_parser().parse_args(["study", "run", "compliance", "--participant", "1", "--tasks", "t1",
                                          "--participants", "2", "--simulate", "--speed", "0"])
    back = parses(run_resume_command(args))
    assert back.resume and back.simulate and back.tasks == "t1" and back.participants == 2 and back.participant == 1
