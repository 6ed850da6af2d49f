"""Slow feature analysis (SFA) of delay-embedded sensorimotor streams, then k-means.

SFA (Wiskott & Sejnowski, Neural Computation 2002) finds the projections of a (possibly
expanded) signal that vary slowest in time under unit variance: whiten the signal, then take
the eigenvectors of the covariance of its time differences with the smallest eigenvalues.  A
contingency changes rarely (the wall moves with probability ``p_env`` per step) while the
readings and the motor move every step, so the contingency should be among the slowest
features.  Each step's input is its standardised ``(sensor, motor)`` and those of the
``lags - 1`` previous steps of its episode (the first step repeated at an episode's start),
expanded into all its monomials up to ``degree`` (SFA's usual polynomial expansion: on the wall the
wall position ``s cos(theta)`` is a cubic function of one reading, not a linear one); k-means on
the ``n_slow`` slowest features gives the labels.

Hyper-parameters chosen on *train* only: ``lags`` and ``degree`` from ``grid`` (expansions of more
than ``max_terms`` terms skipped) by SFA's own objective, the Delta value (slowness) of the
slowest feature on train episodes held out from the fit (the last ``1 / holdout`` of them); in the unknown-k track ``k`` in 2..``k_max`` by
the silhouette of the k-means on a seeded sample of train steps.  Retina: no stream to slow
down; the visual-field or pixel map of ``_pipeline.py``.
"""
from __future__ import annotations

import numpy as np
from sklearn.cluster import KMeans
from sklearn.metrics import silhouette_score

import smcbench
from smcbench.states import sensorimotor_features

from ._pipeline import GraphPipeline, sensorimotor_form

#: (lags, degree) candidates
GRID = ((1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (5, 1), (5, 2), (10, 1))


def delay_embed(x: np.ndarray, episode: np.ndarray, lags: int) -> np.ndarray:
    """``[x_t, x_{t-1}, ..., x_{t-lags+1}]`` per step, within episodes (start repeated)."""
    n = len(x)
    start = np.r_[0, np.nonzero(episode[1:] != episode[:-1])[0] + 1]
    first = np.repeat(start, np.diff(np.r_[start, n]))           # each step's episode start
    idx = np.arange(n)[:, None] - np.arange(lags)[None, :]
    idx = np.maximum(idx, first[:, None])
    return x[idx].reshape(n, -1)


def n_terms(n_inputs: int, degree: int) -> int:
    """Number of monomials of degree 1..``degree`` in ``n_inputs`` variables."""
    from math import comb
    return comb(n_inputs + degree, degree) - 1


def polynomial_expand(z: np.ndarray, degree: int) -> np.ndarray:
    """``z`` and all its monomials up to ``degree`` (no constant)."""
    if degree == 1:
        return z
    from sklearn.preprocessing import PolynomialFeatures
    return PolynomialFeatures(degree, include_bias=False).fit_transform(z)


class SFAModel:
    """Linear SFA: whitening, then the slowest directions of the whitened differences."""

    def fit(self, X: np.ndarray, episode: np.ndarray, n_slow: int) -> "SFAModel":
        self.mean_ = X.mean(axis=0)
        cov = np.cov(X - self.mean_, rowvar=False)
        ev, V = np.linalg.eigh(np.atleast_2d(cov))
        keep = ev > 1e-10 * ev.max()                            # drop degenerate directions
        self.whiten_ = V[:, keep] / np.sqrt(ev[keep])
        Z = (X - self.mean_) @ self.whiten_
        dZ = differences(Z, episode)
        dev, dV = np.linalg.eigh(np.atleast_2d(np.cov(dZ, rowvar=False)))
        self.directions_ = self.whiten_ @ dV[:, :n_slow]          # slowest first
        self.delta_ = dev[:n_slow]
        return self

    def transform(self, X: np.ndarray) -> np.ndarray:
        return (X - self.mean_) @ self.directions_


def differences(Z: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """Time differences of consecutive steps of one episode."""
    same = np.nonzero(episode[1:] == episode[:-1])[0]
    return Z[same + 1] - Z[same]


class SlowFeatures(GraphPipeline):
    """k-means on the slowest features of delay-embedded (sensor, motor)."""

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None, n_slow: int = 1,
                 grid: tuple = GRID, max_terms: int = 300, holdout: int = 5, k_max: int = 40,
                 sample: int = 5000, n_init: int = 5, max_fit_steps: int = 200_000, **kwargs):
        super().__init__(seed=seed, n_contingencies=n_contingencies, **kwargs)
        if not (isinstance(n_slow, int) and n_slow >= 1):
            raise ValueError(f"n_slow must be an integer >= 1, got {n_slow!r}")
        if not grid or not all(int(lags) >= 1 and int(deg) >= 1 for lags, deg in grid):
            raise ValueError(f"grid must list (lags >= 1, degree >= 1) pairs, got {grid!r}")
        self.n_slow = n_slow
        self.grid = tuple((int(lags), int(deg)) for lags, deg in grid)
        self.max_terms = max_terms
        self.max_fit_steps = max_fit_steps
        self.holdout = holdout
        self.k_max = k_max
        self.sample = sample
        self.n_init = n_init

    # -- features -----------------------------------------------------------------------------------
    def _signal(self, obs: smcbench.Observations) -> np.ndarray:
        x = sensorimotor_features(obs)
        return (x - self.mean_) / self.scale_

    def _expand(self, x: np.ndarray, episode: np.ndarray, lags: int, degree: int) -> np.ndarray:
        return polynomial_expand(delay_embed(x, episode, lags), degree)

    def slow_features(self, obs: smcbench.Observations) -> np.ndarray:
        """The ``n_slow`` slowest features of each step of ``obs``."""
        X = self._expand(self._signal(obs), obs.episode, self.lags_, self.degree_)
        return self.sfa_.transform(X)

    # -- protocol -----------------------------------------------------------------------------------
    def fit(self, obs: smcbench.Observations) -> "SlowFeatures":
        """Choose the embedding on held-out train episodes, fit SFA on all of train, cluster."""
        self.form_ = sensorimotor_form(obs.description)
        if self.form_ in ("fields", "pixels"):
            return super().fit(obs)
        x = sensorimotor_features(obs)
        episode = np.asarray(obs.episode)
        if len(x) > self.max_fit_steps:     # the first whole episodes (objects: 1.2M steps x 83)
            ends = np.r_[np.nonzero(episode[1:] != episode[:-1])[0] + 1, len(x)]
            cut = int(ends[ends <= self.max_fit_steps].max(initial=self.max_fit_steps))
            x, episode = x[:cut], episode[:cut]
        self.mean_, self.scale_ = x.mean(axis=0), x.std(axis=0)
        self.scale_[self.scale_ == 0] = 1.0
        x = (x - self.mean_) / self.scale_
        self.lags_, self.degree_, self.heldout_delta_ = self._choose_embedding(x, episode)
        X = self._expand(x, episode, self.lags_, self.degree_)
        self.sfa_ = SFAModel().fit(X, episode, self.n_slow)
        Y = self.sfa_.transform(X)
        self.k_ = self.n_contingencies or self._choose_k(Y)
        self.kmeans_ = KMeans(self.k_, n_init=self.n_init, random_state=self.seed).fit(Y)
        self.summary_ = {"lags": self.lags_, "degree": self.degree_, "k": int(self.k_),
                         "heldout_delta": round(float(self.heldout_delta_), 6)}
        return self

    def predict(self, obs: smcbench.Observations) -> np.ndarray:
        """The k-means cluster of each step's slow features."""
        if self.form_ in ("fields", "pixels"):
            return super().predict(obs)
        return self.kmeans_.predict(self.slow_features(obs)).astype(np.int64)

    # -- selection on train -------------------------------------------------------------------------
    def _choose_embedding(self, x: np.ndarray, episode: np.ndarray) -> tuple[int, int, float]:
        """The (lags, degree) whose SFA, fitted on early train episodes, is slowest on the rest."""
        episodes = np.unique(episode)
        if len(episodes) >= 2:
            held = np.isin(episode, episodes[-max(1, len(episodes) // self.holdout):])
        else:                                       # one long episode: its last part is held out
            held = np.arange(len(x)) >= len(x) * (1 - 1 / self.holdout)
        best = None
        for lags, degree in self.grid:
            if n_terms(x.shape[1] * lags, degree) > self.max_terms:
                continue
            X = self._expand(x, episode, lags, degree)
            model = SFAModel().fit(X[~held], episode[~held], 1)
            y = model.transform(X[held])[:, 0]
            y = y / max(float(y.std()), 1e-12)
            delta = float(np.mean(differences(y[:, None], episode[held]) ** 2))
            if best is None or delta < best[2]:
                best = (lags, degree, delta)
        if best is None:
            raise ValueError(f"no (lags, degree) in grid stays within max_terms={self.max_terms} "
                             f"for {x.shape[1]} inputs")
        return best

    def _choose_k(self, Y: np.ndarray) -> int:
        """k in 2..k_max with the best silhouette on a seeded sample of train steps."""
        rng = np.random.default_rng(self.seed)
        S = Y[rng.choice(len(Y), min(self.sample, len(Y)), replace=False)]
        scores = []
        for k in range(2, min(self.k_max, len(S) - 1) + 1):
            labels = KMeans(k, n_init=2, random_state=self.seed).fit_predict(S)
            scores.append(silhouette_score(S, labels))
        return int(np.argmax(scores)) + 2
