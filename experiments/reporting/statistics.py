"""The statistics of every report: success rates with intervals, paired comparisons, aggregates.

* A success rate ``k/n`` carries its 95% Wilson score interval (never the Wald interval, which
  collapses at 0/n and n/n): :func:`wilson_interval`, written ``45/47 (86-99%)`` by
  :func:`rate_text` (statsmodels' ``proportion_confint``).
* Two methods run on the same episodes are compared by McNemar's exact test on the discordant
  pairs (the episodes one method succeeds on and the other fails): :func:`paired_comparison`
  (statsmodels' ``mcnemar(exact=True)``), said in words by :func:`paired_sentence`.
* Success aggregated over strata (skills, perturbation levels) has a stratified bootstrap
  interval, as rliable does for RL benchmarks (Agarwal et al., NeurIPS 2021): each stratum's
  episodes are resampled on their own, so every resample keeps the design's n per stratum
  (:func:`stratified_interval`, ``scipy.stats.bootstrap`` with one sample per stratum). rliable
  itself is not used: its repository is archived and scipy does the resampling.

The tests check these against published values (Newcombe 1998, Fagerland et al. 2013).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats
from statsmodels.stats.contingency_tables import mcnemar
from statsmodels.stats.proportion import proportion_confint

#: The confidence level of every interval in the reports.
CONFIDENCE = 0.95
#: The significance level below which a report says two methods differ.
ALPHA = 0.05
#: Bootstrap resamples of an aggregate's interval (seeded: a report is the same every build).
N_RESAMPLES = 2000


def wilson_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval (lower, upper) of a success rate ``k`` of ``n``, as fractions;
    (nan, nan) when ``n`` is 0."""
    if not 0 <= k <= n:
        raise ValueError(f"a success count needs 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return math.nan, math.nan
    lower, upper = proportion_confint(k, n, alpha=1 - confidence, method="wilson")
    return float(lower), float(upper)


def rate_text(k: int, n: int) -> str:
    """``k/n`` and its 95% Wilson interval in percent, e.g. ``45/47 (86-99%)`` (``0/0`` alone)."""
    if n == 0:
        return "0/0"
    lower, upper = wilson_interval(k, n)
    return f"{k}/{n} ({100 * lower:.0f}-{100 * upper:.0f}%)"


def successes_text(outcomes: Sequence[bool]) -> str:
    """:func:`rate_text` of a sequence of episode outcomes."""
    return rate_text(int(np.sum(np.asarray(outcomes, dtype=bool))), len(outcomes))


@dataclass(frozen=True)
class PairedComparison:
    """Two methods on the same ``n`` episodes: the episodes only ``a`` succeeds on
    (``only_a``), only ``b`` (``only_b``), and McNemar's exact two-sided p-value."""

    n: int
    successes_a: int
    successes_b: int
    only_a: int
    only_b: int
    p_value: float

    @property
    def differs(self) -> bool:
        """Whether the difference is significant at :data:`ALPHA`."""
        return self.p_value < ALPHA


def paired_comparison(a: Sequence[bool], b: Sequence[bool]) -> PairedComparison:
    """McNemar's exact test of two methods' outcomes on the same episodes (``a[i]`` and
    ``b[i]`` are the same episode). With no discordant pair the p-value is 1."""
    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired outcomes need two equal 1-d sequences, got {a.shape}, {b.shape}")
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    both, neither = int(np.sum(a & b)), int(np.sum(~a & ~b))
    p_value = 1.0
    if only_a + only_b:
        p_value = float(mcnemar([[both, only_a], [only_b, neither]], exact=True).pvalue)
    return PairedComparison(len(a), int(a.sum()), int(b.sum()), only_a, only_b, min(p_value, 1.0))


def p_text(p_value: float) -> str:
    """A p-value as a report writes it: two significant digits, ``< 0.0001`` below that."""
    return "p < 0.0001" if p_value < 1e-4 else f"p = {p_value:.2g}"


def paired_sentence(name_a: str, name_b: str, comparison: PairedComparison) -> str:
    """One plain sentence on a paired comparison: which method succeeds more often and how
    surely, or that the two cannot be told apart at this n."""
    c = comparison
    counts = (f"{c.successes_a}/{c.n} vs {c.successes_b}/{c.n}; discordant episodes "
              f"{c.only_a} for {name_a}, {c.only_b} for {name_b}; McNemar exact "
              f"{p_text(c.p_value)}")  # fmt: skip
    if not c.differs:
        return f"{name_a} and {name_b} cannot be told apart at n = {c.n} ({counts})."
    better, worse = (name_a, name_b) if c.only_a > c.only_b else (name_b, name_a)
    return f"{better} succeeds more often than {worse} ({counts})."


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its interval (lower, upper), in the statistic's units."""

    value: float
    lower: float
    upper: float

    def percent_text(self) -> str:
        """``87% (81-92%)``."""
        if not np.isfinite(self.value):
            return "-"
        return f"{100 * self.value:.0f}% ({100 * self.lower:.0f}-{100 * self.upper:.0f}%)"

    def text(self, digits: int = 2) -> str:
        """``0.87 (0.81-0.92)``."""
        if not np.isfinite(self.value):
            return "-"
        return f"{self.value:.{digits}f} ({self.lower:.{digits}f}-{self.upper:.{digits}f})"


def mean_of_means(*strata: np.ndarray, axis: int = -1) -> np.ndarray:
    """The mean over strata of each stratum's mean (each stratum weighs the same)."""
    return np.mean([np.mean(s, axis=axis) for s in strata], axis=0)


def stratified_interval(
    strata: Sequence[Sequence[float]],
    statistic: Callable[..., np.ndarray] = mean_of_means,
    *,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
    seed: int = 0,
) -> Estimate:
    """``statistic`` of the strata (default: the mean of the strata's mean successes) with its
    stratified bootstrap percentile interval: each stratum resampled with replacement on its
    own (``scipy.stats.bootstrap``, one sample per stratum), ``n_resamples`` times, seeded.

    ``statistic(*strata, axis=-1)`` must be vectorised over the last axis. A stratum that
    is empty is an error; strata that are all constant give a zero-width interval.
    """
    samples = [np.asarray(s, dtype=float) for s in strata]
    if not samples or any(s.ndim != 1 or len(s) == 0 for s in samples):
        raise ValueError("a stratified interval needs at least one stratum, none empty")
    value = float(statistic(*samples, axis=-1))
    if all(np.ptp(s) == 0 for s in samples):
        return Estimate(value, value, value)
    with warnings.catch_warnings():
        # One-episode strata make some resample distributions degenerate: still an interval.
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        result = stats.bootstrap(
            samples, statistic, n_resamples=n_resamples, confidence_level=confidence,
            method="percentile", vectorized=True, random_state=np.random.default_rng(seed),
        )  # fmt: skip
    low, high = result.confidence_interval
    return Estimate(value, float(low), float(high))


def area_under_curve(levels: Sequence[float]) -> Callable[..., np.ndarray]:
    """The statistic of a success curve's normalised area: the trapezoid of the per-level mean
    successes over ``levels`` divided by the levels' range (1: success at every level; 0: none),
    for :func:`stratified_interval` with one stratum per level."""
    x = np.asarray(levels, dtype=float)
    if len(x) < 2 or np.ptp(x) == 0:
        raise ValueError(f"an area under a curve needs two or more distinct levels, got {levels}")
    order = np.argsort(x)

    def area(*strata: np.ndarray, axis: int = -1) -> np.ndarray:
        means = np.stack([np.mean(s, axis=axis) for s in strata], axis=0)[order]
        return np.trapezoid(means, x[order], axis=0) / np.ptp(x)

    return area
