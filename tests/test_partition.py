"""Tests of smcbench/partition.py (spectral, Markov and modularity partitions)."""

from __future__ import annotations

import importlib.util
import random
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from sklearn.metrics import adjusted_rand_score as ari

_PATH = Path(__file__).resolve().parents[1] / "smcbench" / "partition.py"
_spec = importlib.util.spec_from_file_location("smcbench_partition_under_test", _PATH)
P = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(P)


@pytest.fixture(scope="module")
def graphs():
    """Small planted-partition graphs (directed counts, truth), built once."""
    return {(n, k): P.planted_partition(n, k, 12, 0.05, seed=n + k)
            for n, k in [(150, 3), (300, 5), (430, 15), (1000, 10), (2000, 15)]}


def with_isolated(T, truth, m):
    """Append ``m`` states that have no transition at all."""
    n = T.shape[0]
    T2 = sp.block_diag([T, sp.csr_array((m, m))], format="csr")
    return sp.csr_array(T2), np.concatenate([truth, truth.max() + 1 + np.arange(m)]), n


# ---------------------------------------------------------------- generator
def test_planted_partition_is_sparse_balanced_and_deterministic():
    T, y = P.planted_partition(1000, 10, 12, 0.05, seed=3)
    assert sp.issparse(T) and T.format == "csr" and T.shape == (1000, 1000)
    assert T.data.min() >= 1 and np.all(T.data == np.round(T.data))
    assert y.dtype == np.int64 and set(np.bincount(y)) == {100}
    deg = np.diff(P.symmetrize(T).indptr)  # distinct neighbours per state
    assert 10 <= deg.mean() <= 30 and deg.min() > 0
    r, c = T.nonzero()
    assert np.mean(y[r] == y[c]) > 0.9
    T2, y2 = P.planted_partition(1000, 10, 12, 0.05, seed=3)
    assert np.array_equal(y, y2) and (T != T2).nnz == 0


def test_symmetrize_mean_and_zero_diagonal():
    T = sp.coo_array(([2.0, 4.0, 1.0, 5.0], ([0, 1, 0, 2], [1, 0, 2, 2])), shape=(3, 3))
    S = P.symmetrize(T)
    assert S.format == "csr"
    np.testing.assert_allclose(S.toarray(), [[0, 3, 0.5], [3, 0, 0], [0.5, 0, 0]])
    assert S.diagonal().sum() == 0 and (S.data != 0).all()


# ---------------------------------------------------------------- spectral
@pytest.mark.parametrize("key", [(300, 5), (430, 15), (1000, 10), (2000, 15)])
def test_spectral_exact_recovery(graphs, key):
    T, y = graphs[key]
    labels = P.spectral_partition(T, key[1], seed=0)
    assert labels.dtype == np.int64 and labels.shape == y.shape
    assert ari(y, labels) == 1.0


@pytest.mark.parametrize("assign", ["kmeans", "qr"])
def test_spectral_other_discretisations(graphs, assign):
    T, y = graphs[(1000, 10)]
    assert ari(y, P.spectral_partition(T, 10, seed=0, assign=assign)) == 1.0


def test_spectral_dense_path_small_graph(graphs):
    T, y = graphs[(150, 3)]  # below DENSE_EIGH_MAX_N: numpy.linalg.eigh
    assert ari(y, P.spectral_partition(T, 3, seed=0)) == 1.0


def test_spectral_deterministic(graphs):
    T, _ = graphs[(2000, 15)]
    U1, U2 = P.spectral_embedding(T, 15, seed=7), P.spectral_embedding(T, 15, seed=7)
    np.testing.assert_allclose(U1, U2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(U1, axis=1), 1.0)
    assert np.array_equal(P.spectral_partition(T, 15, seed=7), P.spectral_partition(T, 15, seed=7))


def test_spectral_zero_degree_nodes_join_largest_cluster(graphs):
    T, y, n = with_isolated(*graphs[(300, 5)], 7)
    U = P.spectral_embedding(T, 5, seed=0)
    assert np.all(U[n:] == 0)
    labels = P.spectral_partition(T, 5, seed=0)
    assert set(labels) == set(range(5))
    assert ari(y[:n], labels[:n]) == 1.0
    # a largest cluster (the planted ones tie at 60 nodes: which of them is the k-means's order,
    # and that order follows the machine's BLAS kernels)
    sizes = np.bincount(labels[:n])
    assert np.all(labels[n:] == labels[n]) and sizes[labels[n]] == sizes.max()


@pytest.mark.parametrize("key", [(300, 5), (1000, 10), (2000, 15)])
def test_eigengap_finds_planted_k(graphs, key):
    T, _ = graphs[key]
    assert P.eigengap_k(T, 2 * key[1], seed=0) == key[1]


# ---------------------------------------------------------------- Markov
@pytest.mark.parametrize("key", [(300, 5), (430, 15)])
def test_markov_exact_recovery_directed(graphs, key):
    T, y = graphs[key]
    assert ari(y, P.markov_partition(T, inflation=2.0)) == 1.0


def test_markov_exact_recovery_symmetrised_low_inflation(graphs):
    T, y = graphs[(2000, 15)]
    assert ari(y, P.markov_partition(P.symmetrize(T), inflation=1.4)) == 1.0


def test_markov_every_node_once_with_isolated_nodes(graphs):
    T, y, n = with_isolated(*graphs[(300, 5)], 11)
    labels = P.markov_partition(T)
    assert labels.shape == (n + 11,) and labels.min() == 0
    assert np.array_equal(np.unique(labels), np.arange(labels.max() + 1))
    assert ari(y, labels) == 1.0  # isolated states are singletons
    assert np.all(np.bincount(labels)[labels[n:]] == 1)


def test_markov_probability_scale_matrix(graphs):
    T, y = graphs[(430, 15)]
    rs = np.asarray(T.sum(axis=1)).ravel()
    Tp = sp.csr_array(sp.diags_array(1.0 / rs) @ T)  # row-stochastic, entries ~0.05
    assert Tp.data.max() < 0.6
    labels = P.markov_partition(Tp)
    assert labels.max() + 1 == 15  # no singleton explosion (loops scale with the row)
    assert ari(y, labels) == 1.0
    assert ari(labels, P.markov_partition(T * 1e-9)) == 1.0


def test_markov_orientation_and_determinism(graphs):
    T, _ = graphs[(430, 15)]
    a = P.markov_partition(T)
    assert np.array_equal(a, P.markov_partition(sp.csr_array(T.T), orientation="column"))
    assert np.array_equal(a, P.markov_partition(T.tocoo()))


def test_markov_overlap_free_on_symmetric_ties():
    # a path on an odd number of nodes is mcl's classic overlap example
    n = 7
    A = sp.diags_array([np.ones(n - 1), np.ones(n - 1)], offsets=[1, -1], format="csr")
    labels = P.markov_partition(A)
    assert labels.shape == (n,) and np.array_equal(np.unique(labels), np.arange(labels.max() + 1))


# ---------------------------------------------------------------- modularity
def test_modularity_matches_igraph_and_networkx(graphs):
    import igraph as ig
    import networkx as nx

    T, y = graphs[(430, 15)]
    W = P.symmetrize(T)
    U = sp.triu(W, k=1, format="coo")
    g = ig.Graph(n=430, edges=list(zip(U.row.tolist(), U.col.tolist())))
    rng = np.random.default_rng(0)
    for labels in (y, rng.integers(0, 4, 430)):
        q = P.modularity(T, labels)
        assert q == pytest.approx(g.modularity(labels.tolist(), weights=U.data.tolist()), abs=1e-12)
        G = nx.from_scipy_sparse_array(W)
        comms = [set(np.flatnonzero(labels == c)) for c in np.unique(labels)]
        assert q == pytest.approx(nx.community.modularity(G, comms, weight="weight"), abs=1e-12)
    assert P.modularity(T, np.zeros(430, dtype=int)) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("backend", ["igraph", "leiden", "networkx"])
def test_modularity_partition_exact_recovery(graphs, backend):
    T, y = graphs[(1000, 10)] if backend != "networkx" else graphs[(430, 15)]
    labels = P.modularity_partition(T, seed=0, backend=backend)
    assert ari(y, labels) == 1.0


@pytest.mark.parametrize("backend", ["igraph", "leiden"])
def test_modularity_partition_deterministic_and_restores_random(graphs, backend):
    T, _ = graphs[(2000, 15)]
    random.seed(123)
    state = random.getstate()
    a = P.modularity_partition(T, seed=5, backend=backend)
    assert random.getstate() == state
    random.random()
    assert np.array_equal(a, P.modularity_partition(T, seed=5, backend=backend))


# ---------------------------------------------------------------- validation
FUNCS = {
    "symmetrize": lambda A: P.symmetrize(A),
    "spectral_embedding": lambda A: P.spectral_embedding(A, 2, seed=0),
    "spectral_partition": lambda A: P.spectral_partition(A, 2, seed=0),
    "eigengap_k": lambda A: P.eigengap_k(A, 2, seed=0),
    "markov_partition": lambda A: P.markov_partition(A),
    "modularity_partition": lambda A: P.modularity_partition(A, seed=0),
    "modularity": lambda A: P.modularity(A, np.zeros(A.shape[0], dtype=int)),
}
BAD = {
    "non-square": (sp.csr_array(np.ones((3, 4))), "must be square, got shape \\(3, 4\\)"),
    "negative": (sp.csr_array(np.array([[0, -1.0], [1, 0]])), "must be non-negative"),
    "nan": (sp.csr_array(np.array([[0, np.nan], [1, 0]])), "must be finite"),
    "inf": (sp.coo_array(np.array([[0, np.inf], [1, 0]])), "must be finite"),
}


@pytest.mark.parametrize("func", FUNCS)
@pytest.mark.parametrize("bad", BAD)
def test_input_validation(func, bad):
    A, msg = BAD[bad]
    with pytest.raises(ValueError, match=msg) as exc:
        FUNCS[func](A)
    assert "\n" not in str(exc.value)


def test_any_sparse_format_accepted(graphs):
    T, y = graphs[(300, 5)]
    for fmt in ("coo", "csc", "lil", "dok"):
        M = T.asformat(fmt)
        assert ari(y, P.spectral_partition(M, 5, seed=0)) == 1.0
    assert ari(y, P.spectral_partition(sp.csr_matrix(T), 5, seed=0)) == 1.0


def test_input_not_mutated(graphs):
    T, _ = graphs[(300, 5)]
    before = (T.data.copy(), T.indices.copy(), T.indptr.copy())
    P.symmetrize(T), P.markov_partition(T), P.modularity_partition(T, seed=0)
    for a, b in zip(before, (T.data, T.indices, T.indptr)):
        assert np.array_equal(a, b)
