"""A sticky HMM over discretised sensorimotor states, initialised from a spectral partition.

What a generative sequence model adds to the paper's graph partition: the hidden contingency
persists over time (a sticky transition matrix), so each step is labelled from its whole episode
(Viterbi), not from its reading alone.

1. States: k-means codes of standardised ``(sensor, motor)``; their number is
   ``train steps // samples_per_state`` (clipped to ``[min_states, max_states]``).
2. Initial partition: the paper's spectral step (``smcbench.partition``) on the symmetrised
   transition matrix between states ``lag`` steps apart.  The lag is read off the train motor
   alone: the first lag at which the motor's autocorrelation within episodes falls below
   ``lag_correlation``, so the pairs link readings of one contingency taken at unrelated
   motor positions.  Unknown k: the number of modules the map equation (two-level Infomap,
   Markov time 1) finds in that lag graph (``k_rule="infomap"``), or the eigengap of its
   spectrum (``k_rule="eigengap"``).
3. A k-state categorical HMM (hmmlearn): emissions start at each group's state frequencies
   (plus ``emission_floor`` of every state), transitions at stay-probability ``stay``; EM on
   the train episodes refines start, transitions and emissions; labels are the Viterbi path of
   each episode.

Only a continuous body (the wall) is modelled: on patches (objects) the sensor jumps between
positions at almost every step and on the retina every saccade changes what each sensor sees, so
the contingency is not sticky and nothing the HMM assumes holds.  There the submission runs the
paper's pipeline (``_fallback.py``) and its ``summary_`` says ``"model": FALLBACK``: those
records are the paper's pipeline's numbers, not the sticky HMM's.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

import smcbench
from smcbench import graph, partition
from smcbench.states import KMeansStates, sensorimotor_features

from ._fallback import FallbackMixin


def lag_counts(states: np.ndarray, episode: np.ndarray, n_states: int, lag: int) -> sp.csr_matrix:
    """Counts of state pairs ``(s_t, s_{t+lag})`` within episodes."""
    same = episode[lag:] == episode[:-lag]
    r, c = states[:-lag][same], states[lag:][same]
    return sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(n_states, n_states))


def decorrelation_lag(motor: np.ndarray, episode: np.ndarray, threshold: float,
                      max_lag: int) -> int:
    """First lag whose within-episode autocorrelation of the motor (mean over motor columns)
    is below ``threshold`` (``max_lag`` if none is)."""
    m = np.asarray(motor, dtype=np.float64).reshape(len(motor), -1)
    m = (m - m.mean(axis=0)) / np.maximum(m.std(axis=0), 1e-12)
    for lag in range(1, max_lag + 1):
        same = episode[lag:] == episode[:-lag]
        if same.sum() < 2:
            return lag
        if float(np.mean(m[:-lag][same] * m[lag:][same])) < threshold:
            return lag
    return max_lag


def map_equation_k(W: sp.csr_matrix, seed: int, num_trials: int = 5,
                   neighbours: int = 100) -> int:
    """Number of modules of two-level directed Infomap (Markov time 1) on the weighted graph
    ``W``, each row cut to its ``neighbours`` strongest links as the Infomap submission does
    (the map equation's own choice of the number of groups)."""
    import infomap
    C = sp.coo_matrix(graph.knn_sparsify(W, neighbours))
    keep = C.row != C.col
    im = infomap.Infomap(seed=seed + 1, num_trials=num_trials, two_level=True, directed=True,
                         silent=True)
    im.add_nodes(range(W.shape[0]))
    im.add_links(zip(C.row[keep].tolist(), C.col[keep].tolist(), C.data[keep].tolist()))
    im.run()
    return int(im.num_top_modules)


def episode_lengths(episode: np.ndarray) -> np.ndarray:
    """Lengths of the contiguous runs of equal episode ids, in order (hmmlearn's ``lengths``)."""
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    return np.diff(np.r_[starts, len(episode)])


class StickyHMM(FallbackMixin):
    """Sticky categorical HMM over k-means states, started from a lag-L spectral partition.

    Hyper-parameters: ``samples_per_state``, ``min_states``, ``max_states`` (the number of
    states), ``lag_correlation`` and ``max_lag`` (the initial partition's lag), ``stay`` (initial
    stay-probability), ``emission_floor``, ``n_iter`` and ``tol`` of EM, ``k_rule`` and
    ``k_max`` of the unknown-k track.  Every one is fixed or derived from the train split alone.
    """

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None,
                 samples_per_state: int = 200, min_states: int = 50, max_states: int = 1000,
                 lag_correlation: float = 0.5, max_lag: int = 200, stay: float = 0.99,
                 emission_floor: float = 1e-3, n_iter: int = 15, tol: float = 1e-2,
                 k_max: int = 60, k_rule: str = "infomap"):
        self.seed = seed
        self.n_contingencies = n_contingencies
        self.samples_per_state = samples_per_state
        self.min_states = min_states
        self.max_states = max_states
        self.lag_correlation = lag_correlation
        self.max_lag = max_lag
        self.stay = stay
        self.emission_floor = emission_floor
        self.n_iter = n_iter
        self.tol = tol
        self.k_max = k_max
        self.k_rule = k_rule

    def fit(self, obs: smcbench.Observations) -> "StickyHMM":
        """States, lag-L spectral partition, then EM of the sticky HMM on the train episodes."""
        from hmmlearn.hmm import CategoricalHMM

        self._check(obs)
        if self._fit_fallback(obs, own_forms=("continuous",)):
            return self
        episode = np.asarray(obs.episode)
        n = int(np.clip(len(obs) // self.samples_per_state, self.min_states, self.max_states))
        self.n_states_ = n
        self.states_model_ = KMeansStates(n, seed=self.seed).fit(sensorimotor_features(obs))
        s = self.states_model_.states_
        self.lag_ = decorrelation_lag(obs.motor, episode, self.lag_correlation, self.max_lag)
        W = graph.symmetrize(graph.row_normalize(lag_counts(s, episode, n, self.lag_)))
        k = self.n_contingencies
        if k is None and self.k_rule == "infomap":
            k = int(np.clip(map_equation_k(W, self.seed), 2, min(self.k_max, n - 2)))
        elif k is None:
            k = partition.eigengap_k(W, min(self.k_max, n - 2), self.seed)
        self.k_ = k = int(k)
        part = partition.spectral_partition(W, k, self.seed)
        freq = np.bincount(s, minlength=n).astype(np.float64)
        freq /= freq.sum()
        B = np.full((k, n), self.emission_floor) * freq
        B[part, np.arange(n)] += freq
        B /= B.sum(axis=1, keepdims=True)
        A = np.full((k, k), (1.0 - self.stay) / max(k - 1, 1))
        np.fill_diagonal(A, self.stay if k > 1 else 1.0)
        hmm = CategoricalHMM(n_components=k, n_features=n, n_iter=self.n_iter, init_params="",
                             params="ste", random_state=self.seed, tol=self.tol)
        hmm.startprob_ = np.full(k, 1.0 / k)
        hmm.transmat_ = A
        hmm.emissionprob_ = B
        hmm.fit(s[:, None], episode_lengths(episode))
        self.hmm_ = hmm
        self.summary_ = {"n_states": n, "lag": int(self.lag_), "k": k,
                         "em_iterations": int(hmm.monitor_.iter),
                         "stay": float(np.mean(np.diag(hmm.transmat_)))}
        return self

    def predict(self, obs: smcbench.Observations) -> np.ndarray:
        """The Viterbi hidden state of each step, episode by episode."""
        if self.fallback_model_ is not None:
            return self.fallback_model_.predict(obs)
        s = self.states_model_.transform(sensorimotor_features(obs))
        return self.hmm_.predict(s[:, None], episode_lengths(np.asarray(obs.episode))).astype(np.int64)

    def _check(self, obs: smcbench.Observations) -> None:
        for name, low in (("samples_per_state", 1), ("min_states", 2), ("max_states", 2),
                          ("max_lag", 1), ("n_iter", 1), ("k_max", 2)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
                raise ValueError(f"StickyHMM: {name} must be an integer >= {low}, got {value!r}")
        if self.k_rule not in ("infomap", "eigengap"):
            raise ValueError(f"StickyHMM: k_rule must be 'infomap' or 'eigengap', got "
                             f"{self.k_rule!r}")
        if not 0 < self.stay < 1:
            raise ValueError(f"StickyHMM: stay must lie in (0, 1), got {self.stay!r}")
        if self.min_states > self.max_states:
            raise ValueError(f"StickyHMM: min_states {self.min_states} > max_states "
                             f"{self.max_states}")
