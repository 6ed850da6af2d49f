"""``@shortcut-static``: the strongest clustering of single readings, chosen without truth.

The candidates (:mod:`.candidates`) each label a step from its own reading alone.  Which one
labels the steps is decided on the train split alone by *stability*, a standard truth-free
model-selection criterion: each candidate is fitted on two disjoint halves of the train
episodes, both fits label a common sample of train readings, and the candidate whose two
labellings agree best (ARI) wins.  Agreement is discounted by how near the labelling is to a
single group (its effective number of groups, exp of its entropy, minus one, at most 1): a
split of nearly everything into one group agrees with itself trivially.  A candidate that is a
fixed rule of quantiles (``ranked=False``) is reproducible by construction and is not ranked.
Ties (to two decimals) go to the finer partition.  The record's ``summary`` names the chosen
candidate and each candidate's score.

:func:`candidate_labels` gives every candidate's labels (its half-A fit, the very labeller the
choice would use), so that the evaluator can publish the best of them on the test truth
(``@shortcut-static-best``, :mod:`smcbench.evaluation.references`): the envelope a sceptic who
tried every candidate would report.  A :class:`CandidatePool` fits every candidate once and
labels the steps with each once, so that ``@shortcut-static``, ``@shortcut-sensor`` (a subset
of the candidates) and the envelope, which the evaluator computes on the same instance, share
one set of fits (each fit is a deterministic function of the readings, k and the seed, so the
labels are the same as when each row fitted its own).
"""
from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .candidates import CANDIDATES, SENSOR_ONLY, Labeller, Part, radius_clusters, recurs
from .common import Given, rng_for, subsample, unlabelled

LOG = logging.getLogger(__name__)
#: readings each half's fit uses at most, and the common sample both halves label
FIT_SIZE = 8_000
CHECK_SIZE = 5_000


@dataclass(frozen=True)
class Fitted:
    """One candidate fitted on both train halves: its truth-free score and half A's labeller."""

    name: str
    score: float
    groups: int
    label: Labeller


def halves(episode: np.ndarray, seed: int, whole_episodes: bool) -> tuple[np.ndarray, np.ndarray]:
    """Two disjoint random halves of the train steps: of the episodes where readings recur
    (recurrence is counted per episode), else of the steps (so that both halves see every
    part of the world)."""
    rng = rng_for(seed, 0x4A1F)
    ep = np.unique(episode, return_inverse=True)[1].ravel()
    if whole_episodes and ep.max(initial=0) >= 1:
        odd = rng.permutation(int(ep.max()) + 1)[ep] % 2 == 1
    else:
        odd = rng.permutation(len(ep)) % 2 == 1
    return np.nonzero(~odd)[0], np.nonzero(odd)[0]


def _sample(idx: np.ndarray, size: int, seed: int, tag: int, whole_episodes: bool,
            episode: np.ndarray) -> np.ndarray:
    """Up to ``size`` of ``idx``: whole episodes drawn at random (recurrence is counted per
    episode), else steps drawn at random."""
    if len(idx) <= size:
        return idx
    if whole_episodes:
        eps = np.unique(episode[idx])
        per = len(idx) / len(eps)
        n_ep = max(2, int(size / per))
        pick = np.sort(rng_for(seed, tag).choice(eps, min(n_ep, len(eps)), replace=False))
        return idx[np.isin(episode[idx], pick)]
    return idx[subsample(len(idx), seed, size, tag)]


def effective_groups(labels: np.ndarray) -> float:
    """exp(entropy) of a labelling's group shares: its number of groups, evenness counted."""
    p = np.bincount(np.unique(labels, return_inverse=True)[1].ravel()) / max(len(labels), 1)
    p = p[p > 0]
    return float(np.exp(-(p * np.log(p)).sum()))


def fit_candidates(given: Given, names: tuple[str, ...] | None = None,
                   stable: bool = True) -> list[Fitted]:
    """Every candidate of ``names`` (default all) that applies to the readings, fitted on
    both train halves and scored by stability (see the module's docstring), in
    :data:`CANDIDATES` order; with ``stable`` False, fitted on half A only (score NaN)."""
    from threadpoolctl import threadpool_limits

    from ..metrics import ari
    tr = given.train
    whole = recurs(given)
    part = Part(np.asarray(tr.sensor), np.asarray(tr.motor), np.asarray(tr.episode))
    a_idx, b_idx = halves(part.episode, given.seed, whole)
    a_idx = _sample(a_idx, FIT_SIZE, given.seed, 0xA1, whole, part.episode)
    b_idx = _sample(b_idx, FIT_SIZE, given.seed, 0xB2, whole, part.episode)
    check = part.take(subsample(len(part.sensor), given.seed, CHECK_SIZE, tag=0xC3))
    out = []
    for name, cand in CANDIDATES.items():
        if (names is not None and name not in names) or not cand.applies(given, whole):
            continue
        t0 = time.perf_counter()
        ia, ib = (i if len(i) <= cand.cap else i[subsample(len(i), given.seed, cand.cap, 0xD4)]
                  for i in (a_idx, b_idx))
        with threadpool_limits(1):
            la = cand.fit(part.take(ia), given.k, given.seed)
            if not stable:
                out.append(Fitted(name, float("nan"), 0, la))
                continue
            lb = cand.fit(part.take(ib), given.k, given.seed)
            ya, yb = la(check.sensor, check.motor), lb(check.sensor, check.motor)
        LOG.debug("candidate %s fitted twice in %.1f s", name, time.perf_counter() - t0)
        groups = min(len(np.unique(ya)), len(np.unique(yb)))
        even = min(1.0, (effective_groups(ya) + effective_groups(yb)) / 2 - 1.0)
        score = float(ari(ya, yb)) * even if groups >= 2 else -1.0
        out.append(Fitted(name, round(score, 4), groups, la))
    return out


class CandidatePool:
    """Every applicable candidate fitted once on ``given`` (both train halves, scored by
    stability, :func:`fit_candidates`) and each one's train and test labels computed once, on
    first use: the shared work of the rows that choose among, or publish, the candidates.

    It depends on ``given`` through its readings, k and seed only (the candidates read nothing
    else), so a pool made for one track serves the other where k is the same."""

    def __init__(self, given: Given) -> None:
        self.given = given
        self._fitted: list[Fitted] | None = None
        self._labels: dict[str, dict[str, np.ndarray]] = {}
        self._lock = threading.RLock()

    def fitted(self, names: tuple[str, ...] | None = None) -> list[Fitted]:
        """The fitted candidates of ``names`` (default all), in :data:`CANDIDATES` order."""
        with self._lock:
            if self._fitted is None:
                self._fitted = fit_candidates(self.given)
        return [f for f in self._fitted if names is None or f.name in names]

    def labels(self, name: str) -> dict[str, np.ndarray]:
        """Candidate ``name``'s train and test labels (its half-A fit), fresh copies."""
        with self._lock:
            if name not in self._labels:
                fit = {f.name: f for f in self.fitted()}
                if name not in fit:
                    raise ValueError(f"static candidate {name!r} does not apply to these readings")
                self._labels[name] = _apply(fit[name].label, self.given)
            return {k: v.copy() for k, v in self._labels[name].items()}


def stability(given: Given, names: tuple[str, ...] | None = None,
              pool: CandidatePool | None = None) -> tuple[str, dict[str, float], Labeller]:
    """(chosen candidate, score of each, the chosen one's labeller fitted on half A), over
    the candidates ``names`` (default all) that apply to the readings; ``pool`` holds the
    fits already made on ``given``'s readings."""
    fitted = [f for f in (pool.fitted(names) if pool is not None else fit_candidates(given, names))
              if CANDIDATES[f.name].ranked]
    if not fitted:
        raise ValueError(f"no static candidate of {names} applies to these readings")
    best = max(enumerate(fitted), key=lambda f: (round(f[1].score, 2), f[1].groups, -f[0]))[1]
    return best.name, {f.name: f.score for f in fitted}, best.label


def _apply(label: Labeller, given: Given) -> dict[str, np.ndarray]:
    from threadpoolctl import threadpool_limits
    with threadpool_limits(1):
        return {"labels_train": label(np.asarray(given.train.sensor), np.asarray(given.train.motor)),
                "labels_test": label(np.asarray(given.test.sensor), np.asarray(given.test.motor))}


def static(given: Given, names: tuple[str, ...] | None = None,
           pool: CandidatePool | None = None) -> dict[str, Any]:
    """``@shortcut-static``: every step labelled by the most stable single-reading clustering
    (of the candidates ``names``, default all); ``pool``: the fits made on ``given``'s
    readings (the same labels as fitting here, made once)."""
    if given.k < 2:
        return unlabelled(given)
    best, scores, label = stability(given, names, pool)
    out = pool.labels(best) if pool is not None else _apply(label, given)
    out["summary"] = {"candidate": best, **{f"stability.{k}": v for k, v in scores.items()}}
    return out


def candidate_labels(given: Given, names: tuple[str, ...] | None = None,
                     pool: CandidatePool | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Every applicable candidate's train and test labels (its half-A fit, as
    :func:`static` would use it), by name; one unlabelled entry when k < 2.  ``pool``: the
    fits made on ``given``'s readings."""
    if given.k < 2:
        return {"unlabelled": unlabelled(given)}
    if pool is not None:
        return {f.name: pool.labels(f.name) for f in pool.fitted(names)}
    return {f.name: _apply(f.label, given) for f in fit_candidates(given, names, stable=False)}


__all__ = ["CANDIDATES", "SENSOR_ONLY", "CandidatePool", "Fitted", "Part", "candidate_labels", "effective_groups",
           "fit_candidates", "halves", "radius_clusters", "stability", "static"]
