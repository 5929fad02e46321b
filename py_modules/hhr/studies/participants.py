"""Simulated participants: a population of user models drawn from ch. 5's error figures.

A participant model decides, per trial, how the simulated hand deviates from
what was asked (it scales the condition's human-error figures of the study
file, e.g. ch. 5's 63.7 mm / 0.183 rad with the detailed visualisation) and how
the person answers the questionnaires. It is seeded by (study, participant),
so the same participant is the same person on every run and after a resume.

Population (an assumption, documented in README.md): the between-person spread
of ch. 5's absolute position error (SD 28.8 mm on a mean of 63.7 mm, CV 0.45)
sets a log-normal skill factor. *Experts* (the author in ch. 8, near the
fastest times in every mode) err 0.6 times as much as *novices*, with CV 0.2
against the novices' 0.45; the novices' mean is chosen so the population's
mean factor is 1, i.e. the simulated population reproduces the thesis's mean
figures. The fraction of experts comes from ``[simulation].expert_fraction``.

Questionnaire answers are a model too, not a measurement: the TLX overall
level per condition comes from the study's ``[simulation].tlx_mean`` (the
thesis's figures), shifted per person, lowered for experts, plus noise; the
15 comparisons follow a per-person ranking of the six scales (physical and
effort first, as figs. 7.5 and 8.9 show for a heavy robot).
"""
from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np

from hhr.studies import questionnaires as q
from hhr.studies.design import Study, Trial, matches

NOVICE_CV = 28.8 / 63.7     # ch. 5, table 5.1: between-trial SD / mean of the absolute position error
EXPERT_MEAN, EXPERT_CV = 0.6, 0.2
# the error terms a skill factor scales (keys of hhr-sim's [hand.error])
SCALED = ("hand.error.pos_dev_m", "hand.error.rot_dev_rad", "hand.error.speed_var")
SPEED_VAR_MAX = 0.45
# relative importance of the TLX scales for a hand-held robot (figs. 7.5, 8.9: physical and effort dominate)
SCALE_PRIOR = {"mental": 1.0, "physical": 1.6, "temporal": 0.8, "performance": 0.9, "effort": 1.5, "frustration": 0.9}


def _seed(*parts) -> int:
    h = hashlib.sha256("/".join(map(str, parts)).encode()).digest()
    return int.from_bytes(h[:8], "little")


def _lognormal(rng, mean, cv):
    s2 = math.log(1 + cv * cv)
    return float(rng.lognormal(math.log(mean) - s2 / 2, math.sqrt(s2)))


def _select(table: dict, condition_label: str, default):
    """The value of the most specific selector in ``table`` matching the condition."""
    best, best_n = default, -1
    for sel, v in (table or {}).items():
        if matches(condition_label, sel) and sel.count("=") > best_n:
            best, best_n = v, sel.count("=")
    return best


@dataclasses.dataclass
class ParticipantModel:
    study: str
    index: int
    kind: str               # expert | novice
    skill: float            # scales position/orientation/speed deviations (1 = the thesis's mean person)
    tlx_offset: float       # this person's shift of every TLX rating
    importance: dict        # latent importance of each TLX scale (drives the 15 comparisons)
    rating_offset: float    # this person's shift of the 1-5 Likert ratings

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def rng(self, *what) -> np.random.Generator:
        return np.random.default_rng(_seed(self.study, self.index, *what))

    # -- the hand -------------------------------------------------------------
    def sim_overrides(self, study: Study, trial: Trial, nominal: dict) -> dict:
        """Scale the condition's nominal error figures by this person's skill."""
        out = {}
        for k in SCALED:
            if k in nominal:
                out[k] = float(nominal[k]) * self.skill
        if "hand.error.speed_var" in out:
            # beyond ~0.5 the OU speed factor 1 + N(0, var) is often <= 0: the hand stops
            out["hand.error.speed_var"] = min(out["hand.error.speed_var"], SPEED_VAR_MAX)
        return out

    def speed_factor(self, study: Study, trial: Trial) -> float:
        """This trial's mean speed relative to the requested one (ch. 5: people misjudge it)."""
        sd = float(_select(study.simulation.get("speed_bias_sd", {}), trial.condition.label, 0.0))
        f = 1.0 + self.rng("speed", trial.index).normal(0.0, sd * self.skill)
        return float(min(max(f, 0.4), 2.0))

    # -- questionnaires ----------------------------------------------------------
    def tlx_answer(self, study: Study, trial: Trial) -> dict:
        sim = study.simulation
        rng = self.rng("tlx", trial.index)
        level = float(_select(sim.get("tlx_mean", {}), trial.condition.label, 50.0))
        level += self.tlx_offset + (-10.0 if self.kind == "expert" else 0.0) + rng.normal(0, 4.0)
        total_imp = sum(self.importance.values())
        ratings = {}
        for s in q.SCALES:
            # scales this person finds important are rated a little higher
            v = level + 25.0 * (self.importance[s] / total_imp - 1 / 6) * 6 + rng.normal(0, 8.0)
            ratings[s] = int(min(100, max(0, 5 * round(v / 5))))
        comparisons = {}
        for a, b in q.PAIRS:
            pa = self.importance[a] / (self.importance[a] + self.importance[b])
            comparisons[f"{a}/{b}"] = a if rng.random() < pa else b
        return {"ratings": ratings, "comparisons": comparisons}

    def survey_answer(self, study: Study) -> dict:
        rng = self.rng("survey")
        means = study.simulation.get("survey_mean", {})
        tlx_mean = study.simulation.get("tlx_mean", {})
        out: dict[str, int | str] = {}     # item -> rating (likert) or the option chosen
        for it in study.survey:
            if it.kind == "likert":
                m = float(_select(means, it.about, 3.5)) if it.about else 3.5
                # without a configured mean, a level with lower modelled load is rated higher
                if not means and it.about and tlx_mean:
                    levels = [v for sel, v in tlx_mean.items() if matches(sel, it.about)]
                    if levels:
                        m = 3.5 + (50.0 - float(np.mean(levels))) / 12.0
                v = m + self.rating_offset + rng.normal(0, 0.7)
                out[it.id] = int(min(5, max(1, round(v))))
            else:
                # prefer the option with the lowest modelled task load, mostly
                scored = []
                for o in it.options:
                    full = ",".join(filter(None, [o, it.about]))
                    vals = [float(v) for sel, v in tlx_mean.items() if matches(sel, full) or matches(full, sel)]
                    scored.append((float(np.mean(vals)) if vals else 50.0, o))
                best = min(scored)[1]
                out[it.id] = best if rng.random() < 0.6 else it.options[int(rng.integers(len(it.options)))]
        return out


def model_for(study: Study, index: int) -> ParticipantModel:
    """Participant ``index`` of the study's simulated population (deterministic)."""
    rng = np.random.default_rng(_seed(study.id, index, "person"))
    frac = float(study.simulation.get("expert_fraction", 0.5))
    kind = "expert" if rng.random() < frac else "novice"
    # novices' mean is set so the population's mean skill is 1: the study's
    # figures are the thesis participants' means
    novice_mean = 1.0 / (1.0 - (1.0 - EXPERT_MEAN) * frac)
    skill = novice_mean * (_lognormal(rng, EXPERT_MEAN, EXPERT_CV) if kind == "expert" else _lognormal(rng, 1.0, NOVICE_CV))
    sd = float(study.simulation.get("tlx_sd", 12.0))
    importance = {s: float(SCALE_PRIOR[s] * rng.gamma(4.0, 0.25)) for s in q.SCALES}
    return ParticipantModel(study.id, index, kind, skill, float(rng.normal(0, sd)), importance,
                            float(rng.normal(0, 0.5)))


def population(study: Study, n: int | None = None) -> list[ParticipantModel]:
    return [model_for(study, i) for i in range(study.participants if n is None else n)]


def trial_seed(*parts) -> int:
    """A trial's seed from its names and numbers (study, participant, trial, purpose): positive, 31 bits."""
    return _seed(*parts) % (2**31 - 1)
