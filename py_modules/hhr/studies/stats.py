"""Hypothesis tests with effect sizes, stated one- or two-sided (scipy.stats).

``alternative`` is about ``a`` relative to ``b``: "less" tests "a is lower
than b" (ch. 5: "the error is lower with the detailed visualisation"; ch. 7:
"semi/fully automatic modes decrease the task load"), "two-sided" where the
thesis states no direction (ch. 8).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import stats as ss


@dataclasses.dataclass
class TestResult:
    test: str
    alternative: str
    n_a: int
    n_b: int
    statistic: float
    df: float | None
    p: float
    effect: float           # Cohen's d (t-tests) or matched-pairs rank-biserial r (Wilcoxon)
    effect_name: str
    mean_a: float
    mean_b: float
    sd_a: float
    sd_b: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _clean(x, name) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D sample")
    return a


def _sd(a):
    return float(np.std(a, ddof=1)) if len(a) > 1 else float("nan")


def cohens_d_independent(a, b) -> float:
    """(mean_a - mean_b) / pooled SD (n-1 weighting)."""
    a, b = _clean(a, "a"), _clean(b, "b")
    na, nb = len(a), len(b)
    if na < 2 or nb < 2:
        return float("nan")
    sp = math.sqrt(((na - 1) * np.var(a, ddof=1) + (nb - 1) * np.var(b, ddof=1)) / (na + nb - 2))
    return float((a.mean() - b.mean()) / sp) if sp > 0 else float("nan")


def cohens_dz(a, b) -> float:
    """Paired: mean difference / SD of the differences."""
    d = _clean(a, "a") - _clean(b, "b")
    sd = np.std(d, ddof=1) if len(d) > 1 else 0.0
    return float(d.mean() / sd) if sd > 0 else float("nan")


def rank_biserial_paired(a, b) -> float:
    """Matched-pairs rank-biserial correlation (W+ - W-) / (W+ + W-), zero
    differences dropped (as scipy's default zero_method='wilcox')."""
    d = _clean(a, "a") - _clean(b, "b")
    d = d[d != 0]
    if len(d) == 0:
        return 0.0
    r = ss.rankdata(np.abs(d))
    wp, wm = r[d > 0].sum(), r[d < 0].sum()
    return float((wp - wm) / (wp + wm))


def ttest_ind(a, b, alternative="two-sided") -> TestResult:
    """Student's independent-samples t-test (equal variances, as the thesis's t(18))."""
    a, b = _clean(a, "a"), _clean(b, "b")
    if len(a) < 2 or len(b) < 2:
        raise ValueError(f"ttest_ind needs at least 2 values per group, got {len(a)} and {len(b)}")
    r = ss.ttest_ind(a, b, alternative=alternative)
    return TestResult("ttest_ind", alternative, len(a), len(b), float(r.statistic), float(len(a) + len(b) - 2),
                      float(r.pvalue), cohens_d_independent(a, b), "d", float(a.mean()), float(b.mean()),
                      _sd(a), _sd(b))


def _pair(a, b):
    a, b = _clean(a, "a"), _clean(b, "b")
    if len(a) != len(b):
        raise ValueError(f"paired test needs equal-length samples, got {len(a)} and {len(b)}")
    ok = np.isfinite(a) & np.isfinite(b)
    return a[ok], b[ok]


def ttest_rel(a, b, alternative="two-sided") -> TestResult:
    a, b = _pair(a, b)
    if len(a) < 2:
        raise ValueError(f"ttest_rel needs at least 2 pairs, got {len(a)}")
    r = ss.ttest_rel(a, b, alternative=alternative)
    return TestResult("ttest_rel", alternative, len(a), len(b), float(r.statistic), float(len(a) - 1),
                      float(r.pvalue), cohens_dz(a, b), "dz", float(a.mean()), float(b.mean()), _sd(a), _sd(b))


def wilcoxon(a, b, alternative="two-sided") -> TestResult:
    """Wilcoxon signed-rank test on the pairs (ch. 8's finish times)."""
    a, b = _pair(a, b)
    if len(a) < 1 or np.all(a == b):
        raise ValueError("wilcoxon needs at least one pair that differs")
    r = ss.wilcoxon(a, b, alternative=alternative)
    return TestResult("wilcoxon", alternative, len(a), len(b), float(r.statistic), None, float(r.pvalue),
                      rank_biserial_paired(a, b), "r_rb", float(a.mean()), float(b.mean()), _sd(a), _sd(b))


TESTS = {"ttest_ind": ttest_ind, "ttest_rel": ttest_rel, "wilcoxon": wilcoxon}


def run(test: str, a, b, alternative="two-sided") -> TestResult:
    if test not in TESTS:
        raise ValueError(f"test {test!r}: expected one of {', '.join(TESTS)}")
    if alternative not in ("two-sided", "less", "greater"):
        raise ValueError(f"alternative {alternative!r}: expected two-sided, less or greater")
    return TESTS[test](a, b, alternative)
