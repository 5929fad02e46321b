"""NASA-TLX and the appendix B Likert items: scoring, validation, and asking.

NASA-TLX (Hart and Staveland, 1988): six scales rated 0-100 (in steps of 5 on
the official form); the 15 pairwise comparisons give each scale a weight
0..5 (how often it was chosen as the bigger source of load), summing to 15.
Raw TLX = mean of the six ratings; weighted TLX = sum(rating * weight) / 15.
"""
from __future__ import annotations

import itertools
from typing import Callable

SCALES = ("mental", "physical", "temporal", "performance", "effort", "frustration")
TITLES = {"mental": "Mental Demand", "physical": "Physical Demand", "temporal": "Temporal Demand",
          "performance": "Performance", "effort": "Effort", "frustration": "Frustration"}
QUESTIONS = {
    "mental": "How mentally demanding was the task?",
    "physical": "How physically demanding was the task?",
    "temporal": "How hurried or rushed was the pace of the task?",
    "performance": "How successful were you in accomplishing what you were asked to do? (0 perfect, 100 failure)",
    "effort": "How hard did you have to work to accomplish your level of performance?",
    "frustration": "How insecure, discouraged, irritated, stressed, and annoyed were you?",
}
PAIRS = tuple(itertools.combinations(SCALES, 2))   # the 15 comparisons
assert len(PAIRS) == 15


class AnswerError(ValueError):
    """An answer that cannot be stored; the message names the item."""


def check_ratings(ratings: dict) -> dict:
    missing = [s for s in SCALES if s not in ratings]
    if missing:
        raise AnswerError(f"tlx ratings: missing {', '.join(missing)}")
    extra = set(ratings) - set(SCALES)
    if extra:
        raise AnswerError(f"tlx ratings: unknown scale(s) {', '.join(sorted(extra))}")
    out = {}
    for s in SCALES:
        v = ratings[s]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 100:
            raise AnswerError(f"tlx ratings.{s}: expected a number 0..100, got {v!r}")
        out[s] = float(v)
    return out


def weights_from_choices(choices: dict | list) -> dict:
    """Tally the 15 pairwise choices into weights. ``choices`` maps "a/b" (or the
    pair tuple) to the chosen scale, or is a list of the 15 winners in PAIRS order."""
    if isinstance(choices, (list, tuple)):
        if len(choices) != 15:
            raise AnswerError(f"tlx comparisons: expected 15 choices, got {len(choices)}")
        choices = {f"{a}/{b}": c for (a, b), c in zip(PAIRS, choices)}
    w = {s: 0 for s in SCALES}
    seen = set()
    for key, winner in choices.items():
        a, b = key if isinstance(key, tuple) else tuple(key.split("/"))
        pair = tuple(sorted((a, b), key=SCALES.index)) if a in SCALES and b in SCALES else None
        if pair not in PAIRS:
            raise AnswerError(f"tlx comparisons: {key!r} is not a pair of two TLX scales")
        if pair in seen:
            raise AnswerError(f"tlx comparisons: {key!r} answered twice")
        if winner not in pair:
            raise AnswerError(f"tlx comparisons.{key}: the choice must be {pair[0]} or {pair[1]}, got {winner!r}")
        seen.add(pair)
        w[winner] += 1
    if len(seen) != 15:
        missing = [f"{a}/{b}" for a, b in PAIRS if (a, b) not in seen]
        raise AnswerError(f"tlx comparisons: missing {', '.join(missing)}")
    return w


def raw_tlx(ratings: dict) -> float:
    r = check_ratings(ratings)
    return sum(r.values()) / 6


def weighted_tlx(ratings: dict, weights: dict) -> float:
    r = check_ratings(ratings)
    if set(weights) != set(SCALES) or sum(weights.values()) != 15 or any(w < 0 or w > 5 for w in weights.values()):
        raise AnswerError(f"tlx weights {weights!r}: expected six weights 0..5 summing to 15")
    return sum(r[s] * weights[s] for s in SCALES) / 15


def score_tlx(answer: dict) -> dict:
    """A stored TLX answer ({"ratings": {...}, "comparisons": {...}}) -> scores."""
    r = check_ratings(answer.get("ratings", {}))
    out = {"tlx_raw": raw_tlx(r), **{f"tlx_{s}": r[s] for s in SCALES}}
    if "comparisons" in answer:
        w = weights_from_choices(answer["comparisons"])
        out["tlx_weighted"] = weighted_tlx(r, w)
        out.update({f"tlx_w_{s}": float(w[s]) for s in SCALES})
    else:
        out["tlx_weighted"] = out["tlx_raw"]
    return out


def check_survey(items, answers: dict) -> dict:
    """Validate the end-of-study survey answers against the study's items."""
    out = {}
    ids = {i.id for i in items}
    extra = set(answers) - ids
    if extra:
        raise AnswerError(f"survey: unknown item(s) {', '.join(sorted(extra))}")
    for it in items:
        if it.id not in answers:
            raise AnswerError(f"survey: missing {it.id}")
        v = answers[it.id]
        if it.kind == "likert":
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 5:
                raise AnswerError(f"survey.{it.id}: expected an integer 1..5, got {v!r}")
        elif v not in it.options:
            raise AnswerError(f"survey.{it.id}: expected one of {list(it.options)}, got {v!r}")
        out[it.id] = v
    return out


# -- asking in the terminal -----------------------------------------------------
def _ask(prompt: str, parse: Callable[[str], object], read: Callable[[str], str], write) -> object:
    while True:
        text = read(prompt).strip()
        try:
            return parse(text)
        except ValueError as e:
            write(f"  {e}; try again")


def ask_tlx(read: Callable[[str], str] = input, write: Callable[[str], None] = print) -> dict:
    """Ask the six ratings and the 15 comparisons; returns a storable answer."""
    def rating(text):
        v = int(text)
        if not 0 <= v <= 100:
            raise ValueError("a number from 0 to 100")
        return v

    write("NASA-TLX: rate each scale from 0 (very low) to 100 (very high)")
    ratings = {s: _ask(f"  {TITLES[s]}: {QUESTIONS[s]} [0-100] ", rating, read, write) for s in SCALES}
    write("Which contributed more to the workload of this task? (1 or 2)")
    comparisons = {}
    for a, b in PAIRS:
        def pick(text, a=a, b=b):
            if text not in ("1", "2"):
                raise ValueError("answer 1 or 2")
            return a if text == "1" else b
        comparisons[f"{a}/{b}"] = _ask(f"  1) {TITLES[a]}   2) {TITLES[b]}  ", pick, read, write)
    return {"ratings": ratings, "comparisons": comparisons}


def ask_survey(items, read: Callable[[str], str] = input, write: Callable[[str], None] = print) -> dict:
    out = {}
    write("Rate the following (1 - Strongly Disagree, 5 - Strongly Agree)")
    for it in items:
        if it.kind == "likert":
            def lik(text):
                v = int(text)
                if not 1 <= v <= 5:
                    raise ValueError("a number from 1 to 5")
                return v
            out[it.id] = _ask(f"  {it.text} [1-5] ", lik, read, write)
        else:
            write(f"  {it.text}:")
            for k, o in enumerate(it.options, 1):
                write(f"    {k}) {o}")

            def ch(text, it=it):
                k = int(text)
                if not 1 <= k <= len(it.options):
                    raise ValueError(f"a number from 1 to {len(it.options)}")
                return it.options[k - 1]
            out[it.id] = _ask("  choice: ", ch, read, write)
    return out
