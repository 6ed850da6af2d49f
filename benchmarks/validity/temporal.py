"""Temporal reference methods for the wall: a lag-L transition partition and a sticky HMM.

Both use how readings change along the motor (transitions between k-means states of single
readings), never the truth; k is the known-k track's number of contingencies.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from smcbench import graph, partition, states


def lag_counts(states: np.ndarray, episode: np.ndarray, n_states: int, lags) -> sp.csr_matrix:
    """Counts of state pairs (s_t, s_{t+L}) within episodes, summed over the given lags."""
    rows, cols = [], []
    for lag in lags:
        same = episode[lag:] == episode[:-lag]
        rows.append(states[:-lag][same])
        cols.append(states[lag:][same])
    r, c = np.concatenate(rows), np.concatenate(cols)
    return sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(n_states, n_states))


def lag_partition(train, test, k: int, seed: int, lags=(20,), n_states: int = 430) -> dict:
    """Spectral partition of the symmetrised lag-L transition matrix of K k-means states."""
    with threadpool_limits(1):
        model = states.KMeansStates(n_states, seed=seed).fit(states.sensorimotor_features(train))
        s_train = model.states_
        s_test = model.transform(states.sensorimotor_features(test))
        T = graph.row_normalize(lag_counts(s_train, np.asarray(train.episode), n_states, lags))
        part = partition.spectral_partition(graph.symmetrize(T), k, seed)
    return {"labels_train": part[s_train].astype(np.int64), "labels_test": part[s_test].astype(np.int64),
            "states_train": s_train, "states_test": s_test, "partition": part}


def sticky_hmm(train, test, k: int, seed: int, lags=(20,), n_states: int = 430,
               n_iter: int = 15, init: dict | None = None) -> dict:
    """A k-state HMM over the k-means states, initialised from a lag-L partition, fitted by EM.

    Emissions start at each partition group's state frequencies (plus a little of every state),
    transitions at stay-probability 0.99; EM (hmmlearn) refines both on train episodes, and test
    steps take their Viterbi state.
    """
    from hmmlearn.hmm import CategoricalHMM
    base = init or lag_partition(train, test, k, seed, lags, n_states)
    s_train, s_test, part = base["states_train"], base["states_test"], base["partition"]
    freq = np.bincount(s_train, minlength=n_states).astype(np.float64)
    B = np.full((k, n_states), 1e-3) * freq / freq.sum()
    B[part, np.arange(n_states)] += freq / freq.sum()
    B /= B.sum(axis=1, keepdims=True)
    A = np.full((k, k), 0.01 / (k - 1))
    np.fill_diagonal(A, 0.99)

    def lengths(obs) -> np.ndarray:
        _, counts = np.unique(np.asarray(obs.episode), return_counts=True)
        return counts
    with threadpool_limits(1):
        hmm = CategoricalHMM(n_components=k, n_features=n_states, n_iter=n_iter, init_params="",
                             params="ste", random_state=seed, tol=1e-2)
        hmm.startprob_ = np.full(k, 1.0 / k)
        hmm.transmat_ = A
        hmm.emissionprob_ = B
        hmm.fit(s_train[:, None], lengths(train))
        lab_train = hmm.predict(s_train[:, None], lengths(train))
        lab_test = hmm.predict(s_test[:, None], lengths(test))
    return {"labels_train": lab_train.astype(np.int64), "labels_test": lab_test.astype(np.int64),
            "stay": float(np.mean(np.diag(hmm.transmat_)))}
