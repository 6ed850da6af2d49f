"""The leaderboard's statistics: intervals over seeds, paired tests against the best, shared ranks.

Pure functions of numbers (numpy and scipy only); :mod:`smcbench.leaderboard` calls them.

* :func:`t_interval`: the 95 % Student t interval of a mean over seeds.
* :func:`sign_flip_pvalue`: the exact one-sided paired sign-flip (permutation) test of per-seed
  differences, over all ``2**n`` sign patterns.
* :func:`holm`: Holm's step-down correction of a family of p-values.
* :func:`rank_column`: one column of a leaderboard (one dataset and track): the best method by
  mean, each other method tested against it on the seeds both have, Holm over the column, and
  ranks shared by the best group and by exact ties -- never broken by name.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Hashable, Mapping, Sequence

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
ALPHA = 0.05
#: the exact sign-flip test enumerates 2**n patterns up to this many pairs (then a fixed-seed
#: Monte Carlo sample of patterns is used instead)
EXACT_MAX_PAIRS = 16


@dataclass(frozen=True)
class Interval:
    """A mean over ``n`` values and the half-width of its t interval (``None`` when ``n < 2``)."""
    mean: float
    half_width: float | None
    n: int

    @property
    def low(self) -> float | None:
        return None if self.half_width is None else self.mean - self.half_width

    @property
    def high(self) -> float | None:
        return None if self.half_width is None else self.mean + self.half_width


def t_interval(values: Sequence[float | None], confidence: float = CONFIDENCE) -> Interval | None:
    """The mean of ``values`` (``None`` dropped) with its two-sided Student t interval.

    Half-width ``t_{(1+confidence)/2, n-1} * s / sqrt(n)`` with ``s`` the sample standard
    deviation (``ddof=1``): the interval ``scipy.stats.t.interval(confidence, n - 1, mean,
    s / sqrt(n))``.  Identical values give a zero-width interval; a single value has no interval
    (``half_width`` is ``None``); no values give ``None``.
    """
    vals = np.asarray([v for v in values if v is not None], dtype=float)
    n = len(vals)
    if n == 0:
        return None
    mean = float(np.mean(vals))
    if n == 1:
        return Interval(mean, None, 1)
    if np.all(vals == vals[0]):
        return Interval(float(vals[0]), 0.0, n)
    sem = float(np.std(vals, ddof=1)) / np.sqrt(n)
    return Interval(mean, float(stats.t.ppf((1 + confidence) / 2, n - 1) * sem), n)


def sign_flip_pvalue(diffs: Sequence[float], rng_seed: int = 0,
                     n_resamples: int = 100_000) -> float:
    """One-sided p-value that the paired differences ``diffs`` have a positive mean.

    The paired sign-flip permutation test: under the null hypothesis each per-seed difference is
    as likely to have either sign, so the observed sum is compared with the sums of all ``2**n``
    sign patterns; p is the fraction of patterns whose sum is at least the observed one (the
    observed pattern included, so ``p >= 2**-n``; 5 seeds: ``p >= 1/32 = 0.031``).  Exact for
    ``n <= 16`` (:data:`EXACT_MAX_PAIRS`); above, a Monte Carlo estimate with a fixed seed.
    Differences that are all zero give ``p = 1``, no pairs give ``p = 1`` (no evidence).
    """
    d = np.asarray(diffs, dtype=float)
    n = len(d)
    if n == 0 or not np.any(d):
        return 1.0
    observed = d.sum()
    tol = 1e-12 * max(1.0, float(np.abs(d).sum()))
    if n <= EXACT_MAX_PAIRS:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))
        sums = signs @ d
        return float(np.count_nonzero(sums >= observed - tol) / len(sums))
    rng = np.random.default_rng(rng_seed)
    signs = rng.choice((1.0, -1.0), size=(n_resamples, n))
    sums = signs @ d
    return float((np.count_nonzero(sums >= observed - tol) + 1) / (n_resamples + 1))


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-adjusted p-values (step-down, monotone, capped at 1), in the order given.

    A hypothesis is rejected at level alpha when its adjusted p-value is ``<= alpha``; this
    controls the family-wise error rate over the ``m`` comparisons.
    """
    p = np.asarray(pvalues, dtype=float)
    m = len(p)
    order = np.argsort(p, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for i, k in enumerate(order):
        running = max(running, min(1.0, (m - i) * p[k]))
        adjusted[k] = running
    return [float(x) for x in adjusted]


@dataclass(frozen=True)
class Ranked:
    """One method's place in a column."""
    mean: float
    p: float | None            #: raw one-sided p-value against the best (None for the best)
    p_holm: float | None       #: Holm-adjusted over the column
    pairs: int                 #: seeds shared with the best
    best_group: bool           #: the best, or not significantly worse than it
    rank: float                #: the shared rank: 1 for the best group, else by mean (average)


def rank_column(scores: Mapping[Hashable, Mapping[int, float]], digits: int = 3,
                alpha: float = ALPHA) -> dict[Hashable, Ranked]:
    """Rank the methods of one column from their per-seed scores (higher is better).

    ``scores``: method -> {seed: score}; methods without any score are left out.  The best is
    the method with the highest mean (exact ties broken by the scores themselves, never by the
    method's name).  Every other method is compared with it on the seeds both have by
    :func:`sign_flip_pvalue` of (best - other), and the p-values are Holm-corrected over the
    column.  The best and every method not significantly worse (adjusted p > ``alpha``) form the
    best group and share rank 1; the others are ranked after them by their mean rounded to
    ``digits``, equal rounded means sharing the average of their places.
    """
    scores = {k: {int(s): float(v) for s, v in per.items() if v is not None}
              for k, per in scores.items()}
    scores = {k: per for k, per in scores.items() if per}
    if not scores:
        return {}
    means = {k: float(np.mean(list(per.values()))) for k, per in scores.items()}

    def strength(k):
        vals = sorted(scores[k].values())
        return (means[k], vals[0], tuple(vals))

    best = max(scores, key=strength)
    others = [k for k in scores if k != best]
    raw, pairs = {}, {}
    for k in others:
        shared = sorted(set(scores[best]) & set(scores[k]))
        pairs[k] = len(shared)
        raw[k] = sign_flip_pvalue([scores[best][s] - scores[k][s] for s in shared])
    adjusted = dict(zip(others, holm([raw[k] for k in others]))) if others else {}
    group = {best} | {k for k in others if adjusted[k] > alpha}
    rest = sorted((k for k in others if k not in group), key=lambda k: -round(means[k], digits))
    ranks = {k: 1.0 for k in group}
    place = len(group) + 1
    i = 0
    while i < len(rest):
        j = i
        key = round(means[rest[i]], digits)
        while j < len(rest) and round(means[rest[j]], digits) == key:
            j += 1
        shared_rank = place + i + (j - i - 1) / 2
        for k in rest[i:j]:
            ranks[k] = shared_rank
        i = j
    return {k: Ranked(means[k], raw.get(k), adjusted.get(k), pairs.get(k, len(scores[k])),
                      k in group, ranks[k]) for k in scores}


def format_rank(rank: float, shared: bool) -> str:
    """``1`` / ``1=`` (shared by several) / ``4.5`` (average of tied places)."""
    text = f"{rank:g}" if rank == int(rank) else f"{rank:.1f}"
    return text + ("=" if shared else "")
