"""The parts of running a study that need no rig: storage, trial setup, answers, the participant model."""
from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from hhr.studies import design, kinds, participants, session, storage


@pytest.fixture
def compliance(repo):
    return design.load(repo / "config/studies/compliance.toml")


def test_write_json_is_atomic_and_replaces(tmp_path):
    p = tmp_path / "a" / "s.json"
    storage.write_json(p, {"x": 1})
    storage.write_json(p, {"x": 2})
    assert json.loads(p.read_text()) == {"x": 2}
    assert [f.name for f in p.parent.iterdir()] == ["s.json"]    # no temporary left behind
    with pytest.raises(TypeError):
        storage.write_json(p, {"x": object()})
    assert json.loads(p.read_text()) == {"x": 2}                 # a failed write leaves the old file


def test_toml_writer_round_trips(tmp_path):
    data = {"seed": 3, "hand": {"path": "waypoints", "waypoints": [[0.0, 1.0, 2.0, 3.0]], "error": {"x": 0.5}},
            "flag": True}
    storage.write_toml(tmp_path / "w.toml", data)
    assert tomllib.loads((tmp_path / "w.toml").read_text()) == data
    assert storage.merge_flat({"a": {"b": 1}}, {"a.c": 2, "d": 3}) == {"a": {"b": 1, "c": 2}, "d": 3}


def test_compliance_trial_sweeps_the_requested_line(compliance):
    trial = compliance.plan(0)[0]
    sim, env = kinds.Compliance.setup(compliance, trial, speed_factor=0.5)
    wp = sim["hand.waypoints"]
    assert wp[1][1:] == [0.5, -0.3, 1.0] and wp[2][1:] == [0.5, 0.3, 1.0]
    assert wp[2][0] - wp[1][0] == pytest.approx(0.6 / 0.15)        # 0.6 m at half of 0.3 m/s
    assert float(env["HHR_SIM_DURATION"]) == pytest.approx(0.5 + 1.5 * 0.6 / 0.15 + 0.5 + 0.2)
    assert sim["hand.attitude_rpy"] == pytest.approx([0, 0, 0])
    # the world config the sim gets validates
    from hhr.config import from_dict
    from hhr.sim.world import SimConfig
    cfg = storage.merge_flat({}, {**sim, **compliance.level_sim[("vis", "detailed")]})
    from_dict(SimConfig, cfg)


def test_participant_models_are_deterministic_and_experts_err_less(compliance):
    a, b = participants.model_for(compliance, 3), participants.model_for(compliance, 3)
    assert a == b
    pop = participants.population(design.from_dict({**_raw(compliance)}), 400)
    experts = [p.skill for p in pop if p.kind == "expert"]
    novices = [p.skill for p in pop if p.kind == "novice"]
    assert 120 < len(experts) < 280                                  # expert_fraction 0.5
    assert np.mean([p.skill for p in pop]) == pytest.approx(1.0, abs=0.05)   # the thesis's mean person
    assert np.std(novices) / np.mean(novices) == pytest.approx(participants.NOVICE_CV, abs=0.1)
    assert np.mean(experts) / np.mean(novices) == pytest.approx(participants.EXPERT_MEAN, abs=0.05)
    nominal = compliance.level_sim[("vis", "basic")]
    over = a.sim_overrides(compliance, compliance.plan(3)[0], nominal)
    assert over["hand.error.pos_dev_m"] == pytest.approx(0.0995 * a.skill)


def _raw(study):
    import tomllib
    from pathlib import Path
    return tomllib.loads(Path(study.path).read_text())


def test_model_answers_are_valid(repo):
    from hhr.studies import questionnaires as q
    st = design.load(repo / "config/studies/drawing-control.toml")
    m = participants.model_for(st, 5)
    for t in st.plan(5):
        s = q.score_tlx(m.tlx_answer(st, t))
        assert 0 <= s["tlx_weighted"] <= 100
    assert q.check_survey(st.survey, m.survey_answer(st))


def test_answers_file_must_hold_each_trial(tmp_path, compliance):
    f = tmp_path / "a.json"
    f.write_text(json.dumps({"tlx": {}}))
    a = session.Answers("file", str(f))
    with pytest.raises(session.StudyError, match="no tlx answer for trial 0"):
        a.tlx(compliance, compliance.plan(0)[0])
    with pytest.raises(session.StudyError, match="--answers"):
        session.Answers("file", str(tmp_path / "missing.json"))


def test_missing_rig_is_named(repo, tmp_path):
    text = (repo / "config/studies/spray-assistance.toml").read_text()
    text = text.replace('config = "procman/spray-sim.procman"', 'config = "procman/no-such-rig.procman"')
    text = text.replace('"hhr-paint"]', '"hhr-no-such-program"]')
    f = tmp_path / "study.toml"
    f.write_text(text)
    problems = session.rig_problems(design.load(f))
    assert any("procman/no-such-rig.procman is missing" in p for p in problems), problems
    assert any("hhr-no-such-program" in p for p in problems), problems
    assert session.rig_problems(design.load(repo / "config/studies/spray-assistance.toml")) == []


def test_restrict_and_participant_range(compliance):
    st = session.restrict(compliance, ["t2"], 2)
    assert [t.id for t in st.tasks] == ["t2"] and st.participants == 2
    with pytest.raises(session.StudyError, match="no task"):
        session.restrict(compliance, ["t9"])
    with pytest.raises(session.StudyError, match="participants 0..1"):
        session.Session(st, 2, simulate=True)


def test_drawing_trial_joins_planner_options_and_points_the_sim_at_the_trial_world(repo, tmp_path):
    from hhr.rig import load
    from hhr.rig.runner import expand_exec
    st = design.load(repo / "config/studies/drawing-control.toml")
    s = session.Session(st, 0, root=tmp_path, simulate=True)
    trial = [t for t in s.plan if t.condition.level("control") == "user"][0]
    (tmp_path / "t").mkdir()
    env, _ = s._trial_env(trial, tmp_path / "t")
    assert env["HHR_DRAWING_CONTROL"] == "user"
    if not (repo / st.rig).exists():
        pytest.skip("the drawing rig is not in this tree")
    cfg = session.trial_config(st, env)
    planner, _ = expand_exec(cfg.command("planner").exec, env)
    assert planner[-4:] == ["--set", "planner.mode=user", "--set", f'task.phrase="{trial.task.title}"']
    assert cfg.command("sim").exec.split("--config ")[1].split()[0] == env["HHR_TRIAL_SIM"]
    world = tomllib.loads((tmp_path / "t" / "sim.toml").read_text())
    assert world["robot"]["kind"] == "five_axis"                       # the rig's world, plus the level's
    assert world["hand"]["steer_tau_s"] == (0.45 if trial.condition.level("vis") == "heatmap" else 0.3)
    with pytest.raises(session.StudyError, match="no command 'nope'"):
        session.with_trial_world(load(repo / st.rig), "nope", "x.toml")


def test_drawing_trials_put_the_person_in_control_only_under_user_control(repo, tmp_path):
    """Robot control: the simulated person follows the planner's target (steer); user
    control: the person's own plan over the very design the planner draws (person.py)."""
    from hhr.config import from_dict
    from hhr.drawing.config import load_config
    from hhr.sim.world import SimConfig, World
    st = design.load(repo / "config/studies/drawing-control.toml")
    s = session.Session(st, 0, root=tmp_path, simulate=True)
    seen = set()
    for k, trial in enumerate(s.plan):
        (tmp_path / str(k)).mkdir()
        s._trial_env(trial, tmp_path / str(k))
        world = tomllib.loads((tmp_path / str(k) / "sim.toml").read_text())
        control = trial.condition.level("control")
        seen.add(control)
        assert world["hand"]["path"] == {"robot": "steer", "user": "user"}[control]
        if control == "user":
            w = World(from_dict(SimConfig, world))
            planner_task = load_config(repo / "config/drawing.toml",
                                       [f'task.phrase="{trial.task.title}"']).build_task(repo)
            assert w.person.plan.order == "left_to_right"
            assert [ln.ctrl.tolist() for ln in w.person.task.lines] == [ln.ctrl.tolist() for ln in planner_task.lines]
    assert seen == {"robot", "user"}
