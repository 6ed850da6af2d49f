"""Successor representation (SR) of the paper's state graph, clustered.

The tabular SR of a Markov chain ``P`` with discount ``gamma`` is ``M = (I - gamma P)^-1``
(Dayan, Neural Computation 1993): row ``i`` is the discounted expected occupancy of every state
starting from ``i``.  States of one contingency share their future, so their rows are close;
the SR's eigenvectors are those of ``P`` (Stachenfeld, Botvinick & Gershman, Nature
Neuroscience 2017), and k-means on its rows is a soft, multi-step form of the paper's spectral
step.  ``M`` is dense (n x n); k-means only needs distances between rows, so the rows are
projected on ``n_components`` Gaussian directions (Johnson-Lindenstrauss):
``X = (1 - gamma) M R`` is one sparse LU solve of ``(I - gamma P) X = (1 - gamma) R``, never the
dense inverse.

Hyper-parameters chosen on the *train* graph only: ``gamma`` from ``gammas`` (and, in the
unknown-k track, ``k`` from 2..``k_max``) maximising the Newman modularity of the clustering on
the symmetrised train ``T`` (:func:`smcbench.partition.modularity`).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from sklearn.cluster import KMeans

from smcbench.graph import knn_sparsify, row_normalize
from smcbench.partition import modularity

from ._pipeline import GraphPipeline


def successor_embedding(P: sp.csr_matrix, gamma: float, R: np.ndarray) -> np.ndarray:
    """``(1 - gamma) (I - gamma P)^-1 R`` by one sparse LU factorisation (rows: projected SR)."""
    n = P.shape[0]
    lu = spla.splu(sp.csc_matrix(sp.identity(n, format="csc") - gamma * P))
    return lu.solve((1.0 - gamma) * R)


class SuccessorRepresentation(GraphPipeline):
    """k-means on the rows of the (projected) SR of the row-stochastic ``T``."""

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None,
                 gammas: tuple = (0.9, 0.95, 0.98, 0.99, 0.995), n_components: int = 64,
                 neighbours: int = 100, k_max: int = 40, n_init: int = 10, **kwargs):
        super().__init__(seed=seed, n_contingencies=n_contingencies, **kwargs)
        gammas = tuple(float(g) for g in gammas)
        if not gammas or not all(0.0 < g < 1.0 for g in gammas):
            raise ValueError(f"gammas must be discounts in (0, 1), got {gammas!r}")
        if not (isinstance(k_max, int) and k_max >= 2):
            raise ValueError(f"k_max must be an integer >= 2, got {k_max!r}")
        self.gammas = gammas
        self.n_components = n_components
        self.neighbours = neighbours
        self.k_max = k_max
        self.n_init = n_init

    def partition(self, transitions: sp.csr_matrix) -> np.ndarray:
        """The (gamma, k) whose k-means of SR rows has the highest train modularity."""
        n = transitions.shape[0]
        # the strongest links per state (the objects' recurrence graph is dense), row-stochastic;
        # a state never left keeps itself
        P = row_normalize(knn_sparsify(transitions, self.neighbours))
        stuck = np.asarray(P.sum(axis=1)).ravel() == 0
        P = sp.csr_matrix(P + sp.diags(stuck.astype(np.float64)))
        rng = np.random.default_rng(self.seed)
        R = rng.standard_normal((n, min(self.n_components, n))) / np.sqrt(self.n_components)
        if self.n_contingencies is not None:
            ks = [min(self.n_contingencies, n)]
        else:
            ks = list(range(2, min(self.k_max, n - 1) + 1))
        best = None
        for gamma in self.gammas:
            X = successor_embedding(P, gamma, R)
            for k in ks:
                labels = KMeans(k, n_init=self.n_init, random_state=self.seed).fit_predict(X)
                q = modularity(transitions, labels)
                if best is None or q > best[0]:
                    best = (q, gamma, k, labels.astype(np.int64))
        q, gamma, k, labels = best
        self.info_ = {"gamma": gamma, "k": int(k), "train_modularity": round(float(q), 4)}
        return labels
