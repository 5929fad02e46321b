"""Statistics against reference values (computed by hand or from textbook formulas, cross-checked with scipy)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hhr.studies import stats

A = np.array([4.0, 5.0, 6.0, 7.0, 8.0])
B = np.array([6.0, 7.0, 8.0, 9.0, 10.0, 11.0])


def test_independent_t_matches_the_formula_and_sidedness():
    # pooled variance: (4*2.5 + 5*3.5)/9 = 27.5/9; se = sqrt(sp2*(1/5+1/6)); t = (6-8.5)/se
    sp2 = 27.5 / 9
    t = (6.0 - 8.5) / math.sqrt(sp2 * (1 / 5 + 1 / 6))
    dut = stats.ttest_ind(A, B, alternative="less")
    assert dut.statistic == pytest.approx(t) and dut.df == 9
    from scipy.stats import t as tdist
    assert dut.p == pytest.approx(tdist.cdf(t, 9))                      # one-sided: lower tail
    two = stats.ttest_ind(A, B)
    assert two.p == pytest.approx(2 * tdist.cdf(t, 9))
    assert dut.effect == pytest.approx(-2.5 / math.sqrt(sp2))            # Cohen's d
    assert stats.ttest_ind(A, B, "greater").p == pytest.approx(1 - dut.p)


def test_paired_t_and_dz():
    a = np.array([10.0, 12.0, 9.0, 11.0, 13.0])
    b = np.array([11.0, 14.0, 9.5, 12.0, 15.5])
    d = a - b   # -1, -2, -0.5, -1, -2.5: mean -1.4, sd sqrt(0.675)
    assert d.mean() == pytest.approx(-1.4) and d.std(ddof=1) == pytest.approx(math.sqrt(0.675))
    t = -1.4 / (math.sqrt(0.675) / math.sqrt(5))
    dut = stats.ttest_rel(a, b, alternative="less")
    assert dut.statistic == pytest.approx(t) and dut.df == 4
    assert dut.effect == pytest.approx(-1.4 / math.sqrt(0.675))
    from scipy.stats import t as tdist
    assert dut.p == pytest.approx(tdist.cdf(t, 4))


def test_wilcoxon_exact_and_rank_biserial():
    # differences 1..8 all positive but one (-3): W- = 3, W+ = 33, exact two-sided p = 2*P(W <= 3 | n=8)
    b = np.zeros(8)
    a = np.array([1, 2, -3, 4, 5, 6, 7, 8], float)
    dut = stats.wilcoxon(a, b)
    assert dut.statistic == 3.0
    # P(W <= 3) for n = 8: subsets of {1..8} with sum <= 3: {}, {1}, {2}, {3}, {1,2} -> 5 / 256
    assert dut.p == pytest.approx(2 * 5 / 256)
    assert dut.effect == pytest.approx((33 - 3) / 36)
    assert stats.wilcoxon(a, b, "greater").p == pytest.approx(5 / 256)


def test_bad_inputs():
    with pytest.raises(ValueError, match="equal-length"):
        stats.ttest_rel([1, 2, 3], [1, 2])
    with pytest.raises(ValueError, match="at least 2 values"):
        stats.ttest_ind([1], [1, 2])
    with pytest.raises(ValueError, match="alternative"):
        stats.run("ttest_ind", A, B, "bigger")
    with pytest.raises(ValueError, match="differs"):
        stats.wilcoxon([1, 2], [1, 2])
