"""The reports' statistics against published values and independent formulations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from experiments.reporting import statistics as st


@pytest.mark.parametrize(
    ("k", "n", "lower", "upper"),
    # Newcombe (1998), "Two-sided confidence intervals for the single proportion", Table I,
    # method 3 (Wilson score interval without continuity correction).
    [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611),
     (1, 29, 0.0061, 0.1718)],
)  # fmt: skip
def test_wilson_interval_is_newcombes(k, n, lower, upper):
    got = st.wilson_interval(k, n)
    assert got == pytest.approx((lower, upper), abs=5e-5)


def test_wilson_interval_matches_scipys_binomtest():
    for k, n in [(45, 47), (3, 12), (12, 12)]:
        ci = stats.binomtest(k, n).proportion_ci(method="wilson")
        assert st.wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_rate_text_and_its_edge_cases():
    assert st.rate_text(45, 47) == "45/47 (86-99%)"
    assert st.rate_text(0, 0) == "0/0"
    assert st.rate_text(12, 12).startswith("12/12 (76-100%")
    assert st.successes_text([True, False, True, True]) == st.rate_text(3, 4)
    assert all(map(math.isnan, st.wilson_interval(0, 0)))
    with pytest.raises(ValueError, match="0 <= k <= n"):
        st.wilson_interval(5, 4)


def test_mcnemar_exact_is_fagerlands_example_and_the_binomial_tail():
    # Fagerland, Lydersen & Laake (2013), BMC Med Res Methodol 13:91: b = 1, c = 7 discordant
    # pairs, the exact conditional McNemar test p = 0.070.
    a = [True] * 7 + [False] + [True] * 10 + [False] * 4
    b = [False] * 7 + [True] + [True] * 10 + [False] * 4
    c = st.paired_comparison(a, b)
    assert (c.n, c.only_a, c.only_b) == (22, 7, 1)
    assert c.p_value == pytest.approx(0.0703125, abs=1e-12)
    assert c.p_value == pytest.approx(2 * stats.binom.cdf(1, 8, 0.5), abs=1e-12)
    assert not c.differs


def test_paired_sentences_say_which_is_better_or_that_they_cannot_be_told_apart():
    a, b = [True] * 20 + [False] * 2, [False] * 20 + [True] * 2
    sentence = st.paired_sentence("dmp", "promp", st.paired_comparison(a, b))
    assert sentence.startswith("dmp succeeds more often than promp (20/22 vs 2/22")
    same = st.paired_comparison([True, False, True], [True, True, False])
    assert same.p_value == 1.0
    assert "cannot be told apart at n = 3" in st.paired_sentence("x", "y", same)
    assert st.paired_comparison([True] * 4, [True] * 4).p_value == 1.0
    with pytest.raises(ValueError, match="equal"):
        st.paired_comparison([True], [True, False])


def test_stratified_interval_agrees_with_the_normal_approximation():
    rng = np.random.default_rng(1)
    strata = [rng.random(n) < p for n, p in [(200, 0.7), (300, 0.4), (250, 0.9)]]
    estimate = st.stratified_interval(strata)
    means = [s.mean() for s in strata]
    variances = [m * (1 - m) / len(s) for m, s in zip(means, strata, strict=True)]
    sd = math.sqrt(sum(variances)) / len(strata)
    assert estimate.value == pytest.approx(np.mean(means))
    assert estimate.lower == pytest.approx(estimate.value - 1.96 * sd, abs=0.012)
    assert estimate.upper == pytest.approx(estimate.value + 1.96 * sd, abs=0.012)
    assert st.stratified_interval(strata) == estimate  # seeded


def test_stratified_interval_resamples_within_strata():
    # One stratum always succeeds, one never: a resample keeps both n, so the mean of means
    # is exactly 1/2 in every resample (pooled resampling would vary).
    estimate = st.stratified_interval([np.ones(5), np.zeros(50)])
    assert (estimate.lower, estimate.value, estimate.upper) == (0.5, 0.5, 0.5)
    with pytest.raises(ValueError, match="none empty"):
        st.stratified_interval([np.ones(3), np.zeros(0)])


def test_area_under_curve_is_the_normalised_trapezoid():
    area = st.area_under_curve([0, 10, 20])
    strata = [np.ones(4), np.array([1, 1, 0, 0]), np.zeros(4)]
    assert area(*strata) == pytest.approx((0.5 * (1 + 0.5) * 10 + 0.5 * 0.5 * 10) / 20)
    estimate = st.stratified_interval(strata, area)
    assert estimate.lower < estimate.value < estimate.upper
    with pytest.raises(ValueError, match="two or more distinct levels"):
        st.area_under_curve([5])
