"""Study definitions: loading, validation, and the counterbalancing properties."""
from __future__ import annotations

import collections
import itertools

import pytest

from hhr.config import ConfigError
from hhr.studies import design

STUDIES = ("compliance", "spray-assistance", "drawing-control")


def minimal(**over):
    d = {
        "study": {"id": "s", "kind": "compliance", "participants": 4},
        "factor": [{"name": "vis", "levels": ["a", "b"]}],
        "task": [{"id": "t1"}, {"id": "t2"}],
        "design": {"counterbalance": "permutations", "trials": "task-major"},
        "rig": {"config": "procman/x.procman"},
    }
    for k, v in over.items():
        d[k] = v
    return d


@pytest.mark.parametrize("name", STUDIES)
def test_committed_studies_load(name, repo):
    dut = design.load(repo / "config" / "studies" / f"{name}.toml")
    assert dut.id == name
    for n in range(dut.participants):
        trials = dut.plan(n)
        assert trials and [t.index for t in trials] == list(range(len(trials)))


def test_three_modes_give_all_six_orders(repo):
    dut = design.load(repo / "config/studies/spray-assistance.toml")
    orders = dut.orders
    assert len(orders) == 6 and len(set(orders)) == 6
    labels = {tuple(c.level("mode") for c in o) for o in orders}
    assert labels == set(itertools.permutations(["manual", "semi", "auto"]))
    # 18 participants: each order used by exactly 3
    used = collections.Counter(dut.order_for(n) for n in range(dut.participants))
    assert set(used.values()) == {3}
    # condition-major: three tasks per mode, same task order, TLX after each mode's block
    plan = dut.plan(4)
    assert [t.task.id for t in plan] == ["round0", "round1", "round2"] * 3
    assert [t.questionnaire for t in plan] == [False, False, True] * 3
    assert [t.block for t in plan] == [0, 0, 0, 1, 1, 1, 2, 2, 2]


def test_crossover_gives_eight_orders_changing_one_factor(repo):
    dut = design.load(repo / "config/studies/drawing-control.toml")
    orders = dut.orders
    assert len(orders) == 8 and len(set(orders)) == 8
    for o in orders:
        assert len(set(o)) == 4                       # every condition once
        for a, b in zip(o, o[1:]):
            assert a.differs_in(b) == 1               # one factor changes at a time
    used = collections.Counter(dut.order_for(n) for n in range(dut.participants))
    assert set(used.values()) == {2}                  # 16 participants, 8 orders
    # paired: the phrases keep their order, so phrase-mode pairings rotate
    pairings = collections.Counter((t.task.id, t.condition.label) for n in range(16) for t in dut.plan(n))
    assert set(pairings.values()) == {4}              # each phrase with each mode equally often
    assert all(t.questionnaire for t in dut.plan(0))


def test_crossover_of_three_factors_only_changes_one(repo):
    d = minimal(factor=[{"name": "a", "levels": ["0", "1"]}, {"name": "b", "levels": ["0", "1"]},
                        {"name": "c", "levels": ["0", "1"]}],
                task=[{"id": f"t{i}"} for i in range(8)],
                design={"counterbalance": "crossover", "trials": "paired"})
    dut = design.from_dict(d)
    assert len(dut.orders) == 144   # Hamiltonian paths of the cube: the known count
    for o in dut.orders:
        assert all(a.differs_in(b) == 1 for a, b in zip(o, o[1:]))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_balanced_latin_square(n):
    rows = design.balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    reps = len(rows) // n
    for r in rows:
        assert sorted(r) == list(range(n))
    for pos in range(n):                              # each condition equally often in each position
        assert collections.Counter(r[pos] for r in rows) == {c: reps for c in range(n)}
    follows = collections.Counter((a, b) for r in rows for a, b in zip(r, r[1:]))
    assert set(follows.values()) == {reps}            # carry-over balanced
    assert len(follows) == n * (n - 1)


def test_compliance_alternates_and_half_start_detailed(repo):
    dut = design.load(repo / "config/studies/compliance.toml")
    firsts = collections.Counter(dut.plan(n)[0].condition.level("vis") for n in range(dut.participants))
    assert firsts == {"detailed": 4, "basic": 4}
    plan = dut.plan(0)
    vis = [t.condition.level("vis") for t in plan]
    assert all(a != b for a, b in zip(vis, vis[1:]))  # alternating
    assert [t.task.id for t in plan[:4]] == ["t1", "t1", "t2", "t2"]
    assert plan[0].task.params["speed_mps"] == 0.3


@pytest.mark.parametrize("change, message", [
    ({"design": {"counterbalance": "random", "trials": "task-major"}}, "counterbalance 'random'"),
    ({"design": {"counterbalance": "permutations", "trials": "x"}}, "trials 'x'"),
    ({"factor": [{"name": "vis", "levels": ["a"]}]}, "at least two distinct"),
    ({"factor": [{"name": "vis", "levels": ["a", "b"], "colour": 1}]}, "unknown key(s) colour"),
    ({"study": {"id": "s", "kind": "juggling", "participants": 2}}, "kind 'juggling'"),
    ({"study": {"id": "s", "kind": "compliance", "participants": 0}}, "participants must be >= 1"),
    ({"study": {"id": "s", "kind": "compliance", "participants": "8"}}, "participants: expected int"),
    ({"task": [{"id": "t"}, {"id": "t"}]}, "task ids must be distinct"),
    ({"design": {"counterbalance": "permutations", "trials": "paired"}, "task": [{"id": "t"}]}, "one task per condition"),
    ({"hypothesis": [{"metric": "m", "a": "vis=a", "b": "vis=c", "test": "ttest_ind"}]}, "no factor 'vis' with level 'c'"),
    ({"hypothesis": [{"metric": "m", "a": "vis=a", "b": "vis=b", "test": "anova"}]}, "test 'anova'"),
    ({"rig": {}}, "missing required key 'config'"),
])
def test_bad_studies_are_refused_naming_the_key(change, message):
    with pytest.raises(ConfigError) as e:
        design.from_dict(minimal(**change), "bad.toml")
    assert message in str(e.value) and "bad.toml" in str(e.value)


def test_level_overrides_are_flattened():
    d = minimal()
    d["factor"][0]["level"] = {"a": {"sim": {"hand": {"error": {"pos_dev_m": 0.05}}}, "env": {"X": 1}}}
    dut = design.from_dict(d)
    assert dut.level_sim[("vis", "a")] == {"hand.error.pos_dev_m": 0.05}
    assert dut.level_env[("vis", "a")] == {"X": "1"}


def test_selectors():
    assert design.matches("vis=heatmap,control=robot", "vis=heatmap")
    assert not design.matches("vis=heatmap,control=robot", "vis=heatmap,control=user")
    with pytest.raises(ValueError):
        design.parse_selector("heatmap")
    with pytest.raises(ValueError):
        design.from_dict(minimal()).order_for(-1)
