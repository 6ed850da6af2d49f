"""Graph partitions of a sensorimotor transition matrix into contingencies.

Pure functions on square, finite, non-negative ``scipy.sparse`` matrices
(any format; dense 2-D arrays are accepted too).  Every function is
deterministic given ``seed``: randomness comes from
``numpy.random.default_rng(seed)`` (or is handed to a library as ``seed``),
never from numpy's global state.  Python's global ``random`` state, which
igraph uses, is saved and restored around the call.

Conventions
-----------
* **Orientation.** ``T[i, j]`` is the weight (count or probability) of the
  transition *from* state ``i`` *to* state ``j`` (rows are sources), as in the
  paper and as returned by :func:`planted_partition`.
* **Undirected methods** (spectral, eigengap, modularity) work on
  ``W = symmetrize(T) = (T + T.T) / 2`` with a zero diagonal: self-transitions
  carry no information about which states belong together.
* **Labels** are ``int64`` arrays numbered ``0..c-1`` in order of first
  appearance (node 0 is always in cluster 0), so equal partitions give equal
  arrays.
"""

from __future__ import annotations

import random
import warnings
from typing import Literal

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import eigsh

__all__ = [
    "symmetrize",
    "normalized_affinity",
    "top_eigen",
    "spectral_embedding",
    "spectral_partition",
    "eigengap_k",
    "markov_partition",
    "modularity_partition",
    "ModularityGraph",
    "modularity",
    "planted_partition",
]

#: Below this many (non-isolated) nodes the eigenproblem is solved densely.
DENSE_EIGH_MAX_N = 200


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------
def _as_csr(A, name: str = "A", copy: bool = True) -> sp.csr_array:
    """Validate ``A`` (square, finite, non-negative) and return it as float64 CSR
    (a copy unless ``copy=False``, in which case it may share ``A``'s arrays)."""
    if sp.issparse(A):
        X = sp.csr_array(A, dtype=np.float64, copy=copy)
    elif isinstance(A, np.ndarray) and A.ndim == 2:
        X = sp.csr_array(A.astype(np.float64))
    else:
        raise ValueError(f"{name} must be a 2-D scipy.sparse matrix, got {type(A).__name__}")
    if X.ndim != 2 or X.shape[0] != X.shape[1]:
        raise ValueError(f"{name} must be square, got shape {X.shape}")
    if not X.has_canonical_format:
        if not copy:
            X = X.copy()
        X.sum_duplicates()
    if not np.isfinite(X.data).all():
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    if X.nnz and X.data.min() < 0:
        raise ValueError(f"{name} must be non-negative (min entry {X.data.min():g})")
    if copy:
        X.eliminate_zeros()
    return X


def _canonical(labels: np.ndarray) -> np.ndarray:
    """Renumber labels 0..c-1 in order of first appearance."""
    _, first, inv = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return rank[inv.ravel()]


def _row_ids(X: sp.csr_array) -> np.ndarray:
    """Row index of every stored entry of a CSR matrix."""
    return np.repeat(np.arange(X.shape[0]), np.diff(X.indptr))


def _row_max(X: sp.csr_array) -> np.ndarray:
    """Maximum stored value of each row (0 for empty rows); no Python loop."""
    out = np.zeros(X.shape[0])
    nz = np.diff(X.indptr) > 0
    if nz.any():
        out[nz] = np.maximum.reduceat(X.data, X.indptr[:-1][nz])
    return out


def _row_argmax(X: sp.csr_array) -> np.ndarray:
    """Column of the largest entry of each row (lowest column on ties; -1 if empty)."""
    rows = _row_ids(X)
    # sort by row, then value descending, then column ascending
    order = np.lexsort((X.indices, -X.data, rows))
    out = np.full(X.shape[0], -1, dtype=np.int64)
    nz = np.diff(X.indptr) > 0
    out[nz] = X.indices[order[X.indptr[:-1][nz]]]
    return out


def _normalize_rows(X: sp.csr_array) -> sp.csr_array:
    """Scale every non-empty row to sum 1 (in place on ``X.data``)."""
    s = np.asarray(X.sum(axis=1)).ravel()
    s[s == 0] = 1.0
    X.data /= np.repeat(s, np.diff(X.indptr))
    return X


# --------------------------------------------------------------------------
# 1. symmetrisation
# --------------------------------------------------------------------------
def symmetrize(T) -> sp.csr_array:
    """Return ``(T + T.T) / 2`` as CSR with a zero (unstored) diagonal.

    Self-transitions are dropped because they say nothing about which states
    belong together; explicit zeros are removed.
    """
    X = _as_csr(T, "T", copy=False)
    S = sp.csr_array(X + X.T)
    S.data[_row_ids(S) == S.indices] = 0.0
    S.eliminate_zeros()
    S.data *= 0.5
    return S


# --------------------------------------------------------------------------
# 2. spectral clustering (Ng, Jordan & Weiss 2002)
# --------------------------------------------------------------------------
def normalized_affinity(W: sp.csr_array) -> tuple[sp.csr_array, np.ndarray]:
    """``D^-1/2 W D^-1/2`` restricted to nodes of positive degree, and their index (the matrix
    whose top eigenvectors :func:`spectral_embedding` and :func:`eigengap_k` read)."""
    deg = np.asarray(W.sum(axis=1)).ravel()
    active = np.flatnonzero(deg > 0)
    Wa = W[active][:, active] if active.size < W.shape[0] else W
    d = 1.0 / np.sqrt(deg[active])
    Wa = sp.csr_array(Wa, copy=True)
    Wa.data *= d[_row_ids(Wa)] * d[Wa.indices]
    return Wa, active


def top_eigen(S: sp.csr_array, k: int, rng: np.random.Generator,
              tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Largest-algebraic ``k`` eigenpairs of symmetric ``S``, descending: dense ``eigh`` on small
    problems, else ``eigsh`` from a ``v0`` drawn from ``rng`` (so results repeat per seed)."""
    m = S.shape[0]
    if m < DENSE_EIGH_MAX_N or k >= m - 1:
        vals, vecs = np.linalg.eigh(S.toarray())
        vals, vecs = vals[::-1][:k], vecs[:, ::-1][:, :k]
    else:
        v0 = rng.standard_normal(m)
        vals, vecs = eigsh(S, k=k, which="LA", v0=v0, tol=tol)
        order = np.argsort(vals)[::-1]
        vals, vecs = vals[order], vecs[:, order]
    return vals, vecs


def spectral_embedding(A, k: int, seed: int, tol: float = 1e-6) -> np.ndarray:
    """Ng-Jordan-Weiss embedding: top-``k`` eigenvectors of ``D^-1/2 W D^-1/2``, rows unit length.

    ``W = symmetrize(A)``.  The eigenproblem is solved with
    ``scipy.sparse.linalg.eigsh(which="LA")`` (no shift-invert; ``v0`` drawn
    from ``default_rng(seed)``), or densely with ``numpy.linalg.eigh`` below
    ``DENSE_EIGH_MAX_N`` nodes.  Zero-degree nodes are left out of the
    eigenproblem and get an all-zero row.  Returns an ``(n, k)`` array.
    """
    W = symmetrize(A)
    n = W.shape[0]
    if not 1 <= k:
        raise ValueError(f"k must be >= 1, got {k}")
    S, active = normalized_affinity(W)
    if k > active.size:
        raise ValueError(f"k={k} exceeds the {active.size} nodes of positive degree")
    _, vecs = top_eigen(S, k, np.random.default_rng(seed), tol)
    vecs /= np.linalg.norm(vecs, axis=1, keepdims=True)
    U = np.zeros((n, k))
    U[active] = vecs
    return U


def _cluster_qr(U: np.ndarray) -> np.ndarray:
    """Damle-Minden-Ying column-pivoted-QR discretisation of an embedding."""
    from scipy.linalg import qr, svd

    k = U.shape[1]
    _, _, piv = qr(U.T, pivoting=True, mode="economic")
    ut, _, v = svd(U[piv[:k], :].T)
    return np.abs(U @ (ut @ v)).argmax(axis=1)


def spectral_partition(
    A,
    k: int,
    seed: int,
    tol: float = 1e-6,
    assign: Literal["qr+kmeans", "kmeans", "qr"] = "qr+kmeans",
) -> np.ndarray:
    """Spectral clustering of ``symmetrize(A)`` into at most ``k`` clusters (NJW).

    ``assign`` discretises the embedding: ``"qr"`` is ``cluster_qr``
    (deterministic, O(n k^2)); ``"kmeans"`` is ``KMeans(n_init=10,
    random_state=seed)``; ``"qr+kmeans"`` (default) runs one Lloyd k-means
    started from the ``cluster_qr`` centroids, which was the most accurate
    and by far the fastest at large ``k`` on planted partitions.
    Zero-degree nodes join the largest cluster.  Returns int64 labels
    ``0..c-1`` (``c <= k``; ``c < k`` only if a cluster came out empty).
    """
    U = spectral_embedding(A, k, seed, tol)
    active = np.flatnonzero(np.abs(U).sum(axis=1) > 0)
    X = U[active]
    if assign == "qr":
        lab = _cluster_qr(X)
    elif assign in ("kmeans", "qr+kmeans"):
        from sklearn.cluster import KMeans

        if assign == "kmeans":
            km = KMeans(n_clusters=k, n_init=10, random_state=seed)
        else:
            init_lab = _cluster_qr(X)
            used = np.unique(init_lab)
            idx = np.searchsorted(used, init_lab)
            cent = np.zeros((used.size, k))
            np.add.at(cent, idx, X)
            cent /= np.bincount(idx)[:, None]
            km = KMeans(n_clusters=used.size, init=cent, n_init=1, random_state=seed)
        lab = km.fit_predict(X)
    else:
        raise ValueError(f"assign must be 'qr+kmeans', 'kmeans' or 'qr', got {assign!r}")
    labels = np.full(U.shape[0], -1, dtype=np.int64)
    labels[active] = lab
    if active.size < U.shape[0]:
        labels[labels < 0] = np.bincount(lab).argmax()
    return _canonical(labels)


def eigengap_k(A, k_max: int, seed: int, tol: float = 1e-6) -> int:
    """Number of clusters from the largest eigengap of ``D^-1/2 W D^-1/2``.

    Computes the ``k_max + 1`` largest eigenvalues ``l_1 >= l_2 >= ...`` (of
    the nodes with positive degree) and returns ``argmax_i (l_i - l_{i+1})``,
    i.e. a value in ``1..k_max``.
    """
    if k_max < 1:
        raise ValueError(f"k_max must be >= 1, got {k_max}")
    W = symmetrize(A)
    S, active = normalized_affinity(W)
    m = min(k_max + 1, active.size)
    if m < 2:
        return 1
    vals, _ = top_eigen(S, m, np.random.default_rng(seed), tol)
    return int(np.argmax(-np.diff(vals)) + 1)


# --------------------------------------------------------------------------
# 3. Markov clustering (van Dongen 2000)
# --------------------------------------------------------------------------
try:  # scipy's own SpGEMM kernel, called without its symbolic sizing pass
    from scipy.sparse._sparsetools import csr_matmat as _csr_matmat
except ImportError:  # pragma: no cover - private API moved
    _csr_matmat = None


def _spgemm(A: sp.csr_array, B: sp.csr_array, bound: int) -> sp.csr_array:
    """``A @ B`` for CSR operands with int32 indices, given an upper bound on
    the result's entries.

    scipy's ``A @ B`` first runs a symbolic pass to size the output (about a
    third of the cost); MCL already knows a bound, so the numeric kernel is
    called directly.  Falls back to ``A @ B`` if that private kernel is absent
    or the operands are not int32-indexed.
    """
    ok = (_csr_matmat is not None and bound < np.iinfo(np.int32).max
          and all(x.dtype == np.int32 for x in (A.indptr, A.indices, B.indptr, B.indices)))
    if not ok:
        return sp.csr_array(A @ B)
    m, n = A.shape[0], B.shape[1]
    indptr = np.empty(m + 1, dtype=np.int32)
    indices = np.empty(bound, dtype=np.int32)
    data = np.empty(bound, dtype=np.float64)
    try:
        _csr_matmat(m, n, A.indptr, A.indices, A.data, B.indptr, B.indices, B.data,
                    indptr, indices, data)
    except (TypeError, ValueError):  # pragma: no cover - private signature changed
        return sp.csr_array(A @ B)
    nnz = int(indptr[-1])
    return sp.csr_array((data[:nnz], indices[:nnz], indptr), shape=(m, n))


def _inflate_prune(P: sp.csr_array, inflation: float, threshold: float,
                   max_per_row: int | None) -> sp.csr_array:
    """Inflate rows, drop entries below ``threshold`` of the row mass (never the
    row maximum), keep at most ``max_per_row`` largest, renormalise rows (in place)."""
    m = P.shape[0]
    if inflation == 2.0:
        np.square(P.data, out=P.data)
    else:
        np.power(P.data, inflation, out=P.data)
    counts = np.diff(P.indptr)
    nz = counts > 0
    starts = P.indptr[:-1][nz]
    cut = np.zeros(m)
    cut[nz] = np.minimum(threshold * np.add.reduceat(P.data, starts),
                         np.maximum.reduceat(P.data, starts))
    drop = P.data < np.repeat(cut, counts)
    if drop.any():
        P.data[drop] = 0.0
        P.eliminate_zeros()
        counts = np.diff(P.indptr)
    if max_per_row is not None:
        big = counts > max_per_row
        if big.any():
            # rank entries inside the oversized rows only (value desc, column asc)
            pos = np.flatnonzero(np.repeat(big, counts))
            rows = np.repeat(np.flatnonzero(big), counts[big])
            order = np.lexsort((P.indices[pos], -P.data[pos], rows))
            rank = np.empty_like(order)
            rank[order] = np.arange(order.size) - np.repeat(
                np.cumsum(counts[big]) - counts[big], counts[big])
            P.data[pos[rank >= max_per_row]] = 0.0
            P.eliminate_zeros()
            counts = np.diff(P.indptr)
    nz = counts > 0
    rsum = np.ones(m)
    rsum[nz] = np.add.reduceat(P.data, P.indptr[:-1][nz])
    P.data /= np.repeat(rsum, counts)
    return P


def _mcl_step(P: sp.csr_array, expansion: int, inflation: float, threshold: float,
              max_per_row: int | None, chunk_nnz: int = 1_000_000) -> sp.csr_array:
    """One MCL iteration on row-stochastic ``P``: expand, inflate, prune.

    Rows are processed in blocks whose product has at most about
    ``chunk_nnz`` entries before pruning (a loop over blocks, not nodes), so
    the unpruned expansion never exists as a whole and stays cache-sized.
    """
    n = P.shape[0]
    if P.nnz < np.iinfo(np.int32).max and n < np.iinfo(np.int32).max:
        P = sp.csr_array((P.data, P.indices.astype(np.int32, copy=False),
                          P.indptr.astype(np.int32, copy=False)), shape=P.shape)
    counts = np.diff(P.indptr)
    # upper bound of the entries of each row of P @ P (P has no empty row)
    est = np.add.reduceat(counts[P.indices], P.indptr[:-1])
    np.minimum(est, n, out=est)
    cum = np.concatenate(([0], np.cumsum(est)))
    edges = np.searchsorted(cum, np.arange(chunk_nnz, cum[-1], chunk_nnz))
    bounds = np.unique(np.concatenate(([0], edges, [n])))
    parts = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        R = _spgemm(P[a:b], P, int(cum[b] - cum[a]))
        for _ in range(expansion - 2):
            R = sp.csr_array(R @ P)
        parts.append(_inflate_prune(R, inflation, threshold, max_per_row))
    if len(parts) == 1:
        return parts[0]
    data = np.concatenate([q.data for q in parts])
    indices = np.concatenate([q.indices for q in parts])
    indptr = np.concatenate([[0]] + [np.diff(q.indptr) for q in parts]).cumsum()
    idx = np.int32 if indptr[-1] < np.iinfo(np.int32).max else np.int64
    return sp.csr_array((data, indices.astype(idx, copy=False), indptr.astype(idx)),
                        shape=(n, n))


def markov_partition(
    M,
    inflation: float = 2.0,
    expansion: int = 2,
    loop_weight: float = 1.0,
    prune_threshold: float = 1e-4,
    max_per_column: int | None = 1100,
    max_iter: int = 100,
    tol: float = 1e-6,
    orientation: Literal["row", "column"] = "row",
) -> np.ndarray:
    """Markov clustering (MCL) in scipy.sparse; every node gets exactly one label.

    Orientation: with ``orientation="row"`` (default) ``M[i, j]`` is the weight
    of the move ``i -> j`` (rows are sources, like ``T``); ``"column"`` means
    ``M[i, j]`` is the weight of ``j -> i`` (mcl's native, column-stochastic
    layout).  The graph is *not* symmetrised: pass ``symmetrize(M)`` for that.
    Scale does not matter (counts and probabilities give the same result).

    Self-loops (as in the C ``mcl``): the input diagonal is discarded and each
    node gets a loop of weight ``loop_weight * max`` of its outgoing weights
    (``loop_weight=0`` adds none); a node without outgoing weight gets a loop
    of weight 1, so it is its own attractor.  Then: stochastic normalisation,
    repeat {expansion (matrix power), inflation (elementwise power,
    renormalise), pruning of entries < ``prune_threshold`` and of all but the
    ``max_per_column`` largest per node, renormalise} until the largest change
    is below ``tol``.  Interpretation: each node is sent to the attractor
    holding the largest share of its mass (ties: lowest index); attractors
    that still exchange mass merge (connected components), so clusters never
    overlap and no node is missing.
    """
    X = _as_csr(M, "M")
    if orientation == "column":
        X = sp.csr_array(X.T)
    elif orientation != "row":
        raise ValueError(f"orientation must be 'row' or 'column', got {orientation!r}")
    if inflation <= 1 or expansion < 2 or int(expansion) != expansion:
        raise ValueError("need inflation > 1 and an integer expansion >= 2")
    if loop_weight < 0:
        raise ValueError(f"loop_weight must be >= 0, got {loop_weight}")
    n = X.shape[0]
    X.setdiag(0.0)
    X.eliminate_zeros()
    rmax = _row_max(X)
    loops = np.where(rmax > 0, loop_weight * rmax, 1.0)
    P = sp.csr_array(X + sp.diags_array(loops, format="csr"))
    P.eliminate_zeros()
    P = _normalize_rows(P)
    # Row-stochastic P is the transpose of mcl's column-stochastic matrix,
    # so expansion is P^e and inflation acts on rows.
    for _ in range(max_iter):
        Q = _mcl_step(P, int(expansion), inflation, prune_threshold, max_per_column)
        # every stored entry is >= prune_threshold, so a change of sparsity
        # pattern already means a change > tol; only then compare values
        if Q.nnz == P.nnz or tol >= prune_threshold:
            delta = abs(Q - P).max()
        else:
            delta = np.inf
        P = Q
        if delta < tol:
            break
    else:
        warnings.warn(f"markov_partition: no convergence after {max_iter} iterations",
                      RuntimeWarning, stacklevel=2)
    att = _row_argmax(P)  # every row is non-empty: loops keep mass
    is_att = np.zeros(n, dtype=bool)
    is_att[att] = True
    # edges node -> its attractor, plus attractor <-> attractor mass
    Pc = P.tocoo()
    both = is_att[Pc.row] & is_att[Pc.col]
    rows = np.concatenate([np.arange(n), Pc.row[both]])
    cols = np.concatenate([att, Pc.col[both]])
    G = sp.csr_array((np.ones(rows.size), (rows, cols)), shape=(n, n))
    _, comp = connected_components(G, directed=True, connection="weak")
    return _canonical(comp)


# --------------------------------------------------------------------------
# 4. modularity
# --------------------------------------------------------------------------
def modularity(A, labels, resolution: float = 1.0) -> float:
    """Newman modularity Q of ``labels`` on the undirected graph ``symmetrize(A)``.

    ``Q = sum_c [ w_in(c) / 2m - resolution * (K_c / 2m)^2 ]`` where ``w_in``
    counts both directions of every internal edge and ``K_c`` is the summed
    weighted degree; matches igraph and networkx on loop-free graphs.
    """
    W = symmetrize(A)
    labels = np.asarray(labels).ravel()
    if labels.shape[0] != W.shape[0]:
        raise ValueError(f"labels has {labels.shape[0]} entries for {W.shape[0]} nodes")
    two_m = W.data.sum()
    if two_m == 0:
        return 0.0
    _, lab = np.unique(labels, return_inverse=True)
    lab = lab.ravel()
    Wc = W.tocoo()
    internal = Wc.data[lab[Wc.row] == lab[Wc.col]].sum()
    K = np.bincount(lab, weights=np.asarray(W.sum(axis=1)).ravel())
    return float(internal / two_m - resolution * np.sum((K / two_m) ** 2))


def _igraph_graph(W: sp.csr_array):
    """Undirected weighted igraph Graph from the upper triangle's COO arrays."""
    import igraph as ig

    U = sp.triu(W, k=1, format="coo")
    # a list of int tuples is the fastest input igraph takes (2x an ndarray)
    g = ig.Graph(n=W.shape[0], edges=list(zip(U.row.tolist(), U.col.tolist())))
    return g, U.data


class ModularityGraph:
    """``symmetrize(A)`` prepared once for many modularity maximisations (e.g. a resolution
    search): symmetrising and building the igraph graph cost about as much as one Louvain run.

    ``partition(seed, resolution)`` returns exactly what
    ``modularity_partition(A, seed, resolution, backend)`` returns.
    """

    BACKENDS = ("igraph", "leiden", "networkx")

    def __init__(self, A, backend: Literal["igraph", "leiden", "networkx"] = "igraph"):
        if backend not in self.BACKENDS:
            raise ValueError(f"backend must be 'igraph', 'leiden' or 'networkx', got {backend!r}")
        self.backend = backend
        self.W = symmetrize(A)
        self.n = self.W.shape[0]
        self._graph = None

    def _built(self):
        """The backend's graph, built on first use."""
        if self._graph is None:
            if self.backend in ("igraph", "leiden"):
                self._graph = _igraph_graph(self.W)
            else:
                import networkx as nx

                G = nx.Graph()
                G.add_nodes_from(range(self.n))
                U = sp.triu(self.W, k=1, format="coo")
                G.add_weighted_edges_from(zip(U.row.tolist(), U.col.tolist(), U.data.tolist()))
                self._graph = G
        return self._graph

    def partition(self, seed: int, resolution: float = 1.0) -> np.ndarray:
        """Labels of one modularity maximisation at ``resolution`` with ``seed``."""
        if self.backend in ("igraph", "leiden"):
            g, w = self._built()
            state = random.getstate()
            try:
                random.seed(seed)
                if self.backend == "igraph":
                    cl = g.community_multilevel(weights=w, resolution=resolution)
                else:
                    cl = g.community_leiden(objective_function="modularity", weights=w,
                                            resolution=resolution, n_iterations=-1)
            finally:
                random.setstate(state)
            return _canonical(np.asarray(cl.membership, dtype=np.int64))
        import networkx as nx

        comms = nx.community.louvain_communities(self._built(), weight="weight",
                                                 resolution=resolution, seed=seed)
        members = np.concatenate([np.fromiter(c, dtype=np.int64) for c in comms])
        sizes = np.array([len(c) for c in comms])
        labels = np.empty(self.n, dtype=np.int64)
        labels[members] = np.repeat(np.arange(len(comms)), sizes)
        return _canonical(labels)


def modularity_partition(
    A,
    seed: int,
    resolution: float = 1.0,
    backend: Literal["igraph", "leiden", "networkx"] = "igraph",
) -> np.ndarray:
    """Modularity maximisation on ``symmetrize(A)`` (edge weights kept).

    ``backend="igraph"``: Louvain, ``Graph.community_multilevel``;
    ``"leiden"``: ``Graph.community_leiden(objective_function="modularity",
    n_iterations=-1)``; ``"networkx"``: ``louvain_communities(seed=seed)``
    (20-90x slower).  igraph draws from Python's ``random`` module, which is
    seeded with ``seed`` and restored afterwards.  Several resolutions on one
    graph: :class:`ModularityGraph` (builds the graph once).
    """
    return ModularityGraph(A, backend).partition(seed, resolution)


# --------------------------------------------------------------------------
# 5. planted partitions
# --------------------------------------------------------------------------
def planted_partition(
    n: int,
    k: int,
    p_in_mean_degree: float = 12.0,
    p_out_ratio: float = 0.05,
    seed: int = 0,
) -> tuple[sp.csr_array, np.ndarray]:
    """Directed transition-count matrix with ``k`` planted groups, and the true labels.

    Groups have sizes ``n // k`` or ``n // k + 1`` (random assignment).  Each
    state has ``Poisson(p_in_mean_degree)`` outgoing transitions to uniform
    states of its own group and ``Poisson(p_out_ratio * p_in_mean_degree)``
    to uniform states of other groups; each transition is observed
    ``1 + Poisson(2)`` times (repeats add up).  Self-transitions may occur.
    ``T[i, j]`` counts moves ``i -> j`` (float64).
    """
    if n < 1 or not 1 <= k <= n:
        raise ValueError(f"need n >= 1 and 1 <= k <= n, got n={n}, k={k}")
    if p_in_mean_degree < 0 or p_out_ratio < 0:
        raise ValueError("p_in_mean_degree and p_out_ratio must be non-negative")
    rng = np.random.default_rng(seed)
    labels = rng.permutation(np.arange(n) % k).astype(np.int64)
    members = np.argsort(labels, kind="stable")
    size = np.bincount(labels, minlength=k)
    start = np.concatenate([[0], np.cumsum(size)[:-1]])

    n_in = rng.poisson(p_in_mean_degree, n)
    src_in = np.repeat(np.arange(n), n_in)
    g = labels[src_in]
    dst_in = members[start[g] + (rng.random(src_in.size) * size[g]).astype(np.int64)]

    if k > 1:
        n_out = rng.poisson(p_out_ratio * p_in_mean_degree, n)
        src_out = np.repeat(np.arange(n), n_out)
        h = (labels[src_out] + rng.integers(1, k, src_out.size)) % k
        dst_out = members[start[h] + (rng.random(src_out.size) * size[h]).astype(np.int64)]
    else:
        src_out = dst_out = np.empty(0, dtype=np.int64)

    src = np.concatenate([src_in, src_out])
    dst = np.concatenate([dst_in, dst_out])
    w = 1.0 + rng.poisson(2.0, src.size)
    T = sp.csr_array((w, (src, dst)), shape=(n, n))
    T.sum_duplicates()
    return T, labels
