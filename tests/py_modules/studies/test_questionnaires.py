"""NASA-TLX scoring against a worked example, and answer validation."""
from __future__ import annotations

import pytest

from hhr.studies import questionnaires as q
from hhr.studies.design import SurveyItem

RATINGS = {"mental": 70, "physical": 20, "temporal": 55, "performance": 30, "effort": 60, "frustration": 40}
# the person ranks mental > effort > temporal > performance > frustration > physical,
# so the 15 comparisons tally to weights 5, 0, 3, 2, 4, 1
RANK = ["mental", "effort", "temporal", "performance", "frustration", "physical"]


def comparisons():
    return {f"{a}/{b}": min(a, b, key=RANK.index) for a, b in q.PAIRS}


def test_worked_example():
    w = q.weights_from_choices(comparisons())
    assert w == {"mental": 5, "physical": 0, "temporal": 3, "performance": 2, "effort": 4, "frustration": 1}
    # raw: (70+20+55+30+60+40)/6 = 275/6; weighted: (350+0+165+60+240+40)/15 = 855/15 = 57
    assert q.raw_tlx(RATINGS) == pytest.approx(275 / 6)
    assert q.weighted_tlx(RATINGS, w) == pytest.approx(57.0)
    s = q.score_tlx({"ratings": RATINGS, "comparisons": comparisons()})
    assert s["tlx_weighted"] == pytest.approx(57.0) and s["tlx_w_effort"] == 4 and s["tlx_mental"] == 70


def test_comparisons_as_a_list_in_pair_order():
    winners = [min(a, b, key=RANK.index) for a, b in q.PAIRS]
    assert q.weights_from_choices(winners) == q.weights_from_choices(comparisons())


@pytest.mark.parametrize("mutate, message", [
    (lambda c: c.pop("mental/physical"), "missing mental/physical"),
    (lambda c: c.__setitem__("mental/physical", "effort"), "must be mental or physical"),
    (lambda c: c.__setitem__("mental/mental", "mental"), "not a pair"),
])
def test_bad_comparisons(mutate, message):
    c = comparisons()
    mutate(c)
    with pytest.raises(q.AnswerError, match=message):
        q.weights_from_choices(c)


def test_bad_ratings():
    with pytest.raises(q.AnswerError, match="ratings.effort: expected a number 0..100"):
        q.check_ratings(dict(RATINGS, effort=130))
    with pytest.raises(q.AnswerError, match="missing frustration"):
        q.check_ratings({k: v for k, v in RATINGS.items() if k != "frustration"})


def test_terminal_tlx_reprompts_bad_input():
    answers = iter(["70", "abc", "20", "55", "30", "101", "60", "40"] +
                   ["1" if min(a, b, key=RANK.index) == a else "2" for a, b in q.PAIRS])
    out = []
    got = q.ask_tlx(read=lambda prompt: next(answers), write=out.append)
    assert got["ratings"] == RATINGS
    assert q.score_tlx(got)["tlx_weighted"] == pytest.approx(57.0)
    assert sum("try again" in line for line in out) == 2


def test_survey_likert_and_choice():
    items = [SurveyItem("u", "I understood", "likert", (), ""),
             SurveyItem("p", "preferred", "choice", ("a", "b"), "")]
    answers = iter(["6", "4", "2"])
    got = q.ask_survey(items, read=lambda p: next(answers), write=lambda s: None)
    assert got == {"u": 4, "p": "b"}
    assert q.check_survey(items, got) == got
    with pytest.raises(q.AnswerError, match="survey.u: expected an integer 1..5"):
        q.check_survey(items, {"u": 0, "p": "a"})
    with pytest.raises(q.AnswerError, match="survey.p"):
        q.check_survey(items, {"u": 3, "p": "c"})
