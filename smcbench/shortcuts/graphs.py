"""Cheap partitions of the small neighbourhood graphs the static candidates build.

The graphs of single readings are often degenerate (the flat wall's readings lie on separate
curves: many components, an eigenvalue 1 of high multiplicity), where a Lanczos eigensolver
crawls.  :func:`graph_partition` therefore reads a partition off the components when there
are enough large ones, and otherwise runs LOBPCG with a tolerance and an iteration cap: a
fixed cost per fit, whatever the graph.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .common import nearest_label, rng_for

#: LOBPCG's tolerance and iteration cap (the embedding only feeds a k-means)
EIG_TOL = 1e-4
EIG_ITER = 150


def components(w: sp.spmatrix) -> np.ndarray:
    """Connected components of an undirected graph, as int64 labels."""
    from scipy.sparse.csgraph import connected_components
    return connected_components(w, directed=False)[1].astype(np.int64)


def largest(comp: np.ndarray, k: int) -> np.ndarray:
    """The k largest components as labels 0..k-1, every other node -1."""
    sizes = np.bincount(comp)
    top = np.argsort(-sizes, kind="stable")[:k]
    remap = np.full(len(sizes), -1, np.int64)
    remap[top] = np.arange(len(top))
    return remap[comp]


def graph_partition(w: sp.spmatrix, k: int, seed: int, x: np.ndarray | None = None,
                    min_share: float = 0.005) -> np.ndarray:
    """k groups of the nodes of the symmetric graph ``w``.

    With at least k components holding ``min_share`` of the nodes each, the k largest are the
    groups (what a spectral partition finds on such a graph); the others join the nearest
    group's node in ``x`` (their coordinates), else the largest group.  Otherwise the NJW
    spectral partition, its top-k eigenvectors from capped LOBPCG."""
    from scipy.sparse.linalg import lobpcg
    from sklearn.cluster import KMeans
    n = w.shape[0]
    comp = components(w)
    if int((np.bincount(comp) >= max(min_share * n, 2)).sum()) >= k:
        lab = largest(comp, k)
        rest = lab < 0
        if rest.any():
            lab[rest] = (nearest_label(x[~rest], lab[~rest], x[rest]) if x is not None
                         else 0)
        return lab
    w = sp.csr_matrix(w, dtype=np.float64)
    w = w + sp.identity(n, format="csr") * 1e-6                 # no zero degree
    inv = 1.0 / np.sqrt(np.asarray(w.sum(axis=1)).ravel())
    s = sp.diags(inv) @ w @ sp.diags(inv)
    x0 = rng_for(seed, 0x10B).standard_normal((n, min(k + 2, n - 1)))
    x0[:, 0] = 1.0 / inv                                        # the known top eigenvector
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, vec = lobpcg(s, x0, largest=True, tol=EIG_TOL, maxiter=EIG_ITER)
    u = vec[:, :k]
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    return KMeans(k, n_init=4, random_state=seed).fit_predict(u).astype(np.int64)


__all__ = ["graph_partition", "components", "largest", "EIG_TOL", "EIG_ITER"]
