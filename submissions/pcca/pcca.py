"""PCCA+: the metastable decomposition of the paper's transition matrix.

PCCA+ (Deuflhard & Weber, Linear Algebra Appl. 2005) maps each state to k membership values
``chi = X A`` from a basis ``X`` of the dominant invariant subspace of the row-stochastic ``T``
(its k slowest processes), ``A`` chosen so that ``chi`` sits on a simplex whose vertices are the
most metastable states.  ``T`` is not reversible here (the wall's chains run one way), so ``X``
spans the top-k *real Schur* subspace, as in G-PCCA (Reuter et al., J. Chem. Theory Comput.
2018): the real and imaginary parts of the k eigenvectors of largest modulus (sparse Arnoldi,
seeded start vector), orthonormalised with the constant vector first.  ``A`` comes from the
inner simplex algorithm (Weber & Galliat 2002), and each state goes to its largest membership.

Why not a library: pygpcca's dense Schur sorting did not finish k = 15 on the wall's 430 states
in 150 CPU seconds, and deeptime's ``pcca`` (reversible chains only, dense eigenvectors plus a
Nelder-Mead refinement of ``A``) took 116 s for k = 15 on 430 states; this takes about a second.

* known-k track: k = ``n_contingencies``;
* unknown-k track: k at the largest gap among the moduli of the top ``k_max`` eigenvalues of the
  *train* ``T`` (the number of slow processes).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from smcbench.graph import knn_sparsify, row_normalize

from ._pipeline import GraphPipeline


def dominant_eigen(P: sp.csr_matrix, k: int, seed: int, tol: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` eigenvalues of largest modulus of ``P`` and their eigenvectors, by modulus."""
    n = P.shape[0]
    v0 = np.random.default_rng(seed).random(n) + 0.5
    if k >= n - 2:
        lam, vec = np.linalg.eig(P.toarray())
    else:
        lam, vec = spla.eigs(P, k=k, which="LM", v0=v0, tol=tol, ncv=min(n, max(2 * k + 1, 40)),
                             maxiter=50 * n)
    order = np.argsort(-np.abs(lam), kind="stable")[:k]
    return lam[order], vec[:, order]


def schur_basis(vectors: np.ndarray, k: int) -> np.ndarray:
    """An orthonormal real basis (n x k) of the dominant invariant subspace, constant first."""
    n = vectors.shape[0]
    parts = [np.ones(n)]
    for v in vectors.T:
        parts.append(v.real)
        if np.abs(v.imag).max() > 1e-12:
            parts.append(v.imag)
    Q, R = np.linalg.qr(np.column_stack(parts))
    keep = np.abs(np.diag(R)) > 1e-5 * np.abs(R[0, 0])   # drop the constant eigenvector, repeats
    X = Q[:, keep][:, :k]
    return X * np.sign(X[0, 0]) * np.sqrt(n)                     # first column all ones


def inner_simplex_vertices(X: np.ndarray) -> np.ndarray:
    """Rows of ``X`` spanning the largest simplex, chosen greedily (Weber & Galliat 2002)."""
    k = X.shape[1]
    Y = X[:, 1:] if k > 1 else X.copy()
    first = int(np.argmax(np.linalg.norm(Y - Y.mean(axis=0), axis=1)))
    Y = Y - Y[first]
    vertices = [first]
    for _ in range(1, k):
        norms = np.linalg.norm(Y, axis=1)
        i = int(np.argmax(norms))
        vertices.append(i)
        direction = Y[i] / norms[i]
        Y = Y - np.outer(Y @ direction, direction)
    return np.asarray(vertices)


def pcca_memberships(X: np.ndarray) -> np.ndarray:
    """PCCA+ memberships ``chi = X A`` with ``A`` from the inner simplex algorithm."""
    vertices = inner_simplex_vertices(X)
    return X @ np.linalg.pinv(X[vertices])


class PCCA(GraphPipeline):
    """PCCA+ of the row-stochastic ``T`` on its real Schur subspace; crisp by largest membership."""

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None, k_max: int = 40,
                 neighbours: int = 100, **kwargs):
        super().__init__(seed=seed, n_contingencies=n_contingencies, **kwargs)
        if not (isinstance(k_max, int) and k_max >= 2):
            raise ValueError(f"k_max must be an integer >= 2, got {k_max!r}")
        self.k_max = k_max
        self.neighbours = neighbours

    def partition(self, transitions: sp.csr_matrix) -> np.ndarray:
        """Metastable sets of ``T`` (one id per state)."""
        n = transitions.shape[0]
        # the strongest links per state (the objects' recurrence graph is dense), self-loops kept
        kept = knn_sparsify(transitions, self.neighbours) + sp.diags(transitions.diagonal())
        P = row_normalize(kept)
        stuck = np.asarray(P.sum(axis=1)).ravel() == 0
        P = sp.csr_matrix(P + sp.diags(stuck.astype(np.float64)))
        k = self.n_contingencies
        if k is None:
            lam, _ = dominant_eigen(P, min(self.k_max + 1, n - 1), self.seed)
            moduli = np.abs(lam)
            k = int(np.argmax(moduli[1:-1] - moduli[2:])) + 2   # at least two sets
        k = min(k, n)
        if k == 1:
            self.info_ = {"k": 1}
            return np.zeros(n, dtype=np.int64)
        lam, vec = dominant_eigen(P, min(k + 1, n - 1), self.seed)
        X = schur_basis(vec, k)
        chi = pcca_memberships(X)
        labels = np.unique(chi.argmax(axis=1), return_inverse=True)[1].astype(np.int64)
        self.info_ = {"k": int(k), "min_chi": round(float(chi.min()), 4),
                      "slowest_modulus": round(float(np.abs(lam[min(k, len(lam)) - 1])), 6)}
        return labels
