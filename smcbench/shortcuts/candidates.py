"""The static candidates: clusterings of single readings (sensor and motor), nothing else.

Every candidate labels a step from its own reading alone — no order, no transition, no truth —
so none can discover a contingency from how readings change with action.  Each is a function
``fit(part, k, seed) -> labeller`` (:data:`CANDIDATES`, with the readings it applies to and the
number of readings it is fitted on, kept small so that a fit takes well under a second):

* generic models of standardised readings: k-means, full-covariance Gaussian mixtures with k
  and 2k components, k-means of a PCA embedding and of random Fourier features, k-means of
  the sensor alone, per-dimension quantile bins (of the first principal axis of the sensor,
  and the grid of sensor and motor bins), HDBSCAN density clusters;
* neighbourhood graphs: single linkage (radius graph), the 10-nearest-neighbour graph's
  spectral partition, a tangent-consistent curve tracer (readings linked when each lies on
  the other's local slope);
* the known tricks of the standard worlds, chosen by the body's form: k-means of the flat
  wall's invariant ``s cos(theta)``; where readings recur exactly (a discrete sensor), the
  "recurring patch vs background" split, the components of recurring patches that share
  sensor values, and quantile bins of how often a reading recurs.

A candidate marked ``ranked=False`` (a fixed rule of quantiles, reproducible by construction,
so that stability cannot rank it) takes part in the envelope only, never in the truth-free
choice.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .common import Given, nearest_label, rng_for, row_keys
from .graphs import graph_partition, largest

#: a candidate's labeller: readings (sensor, motor) -> labels
Labeller = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Part:
    """Single readings of some train steps, with their episode ids (for recurrence counts)."""

    sensor: np.ndarray
    motor: np.ndarray
    episode: np.ndarray

    def take(self, idx: np.ndarray) -> "Part":
        """The readings at ``idx``."""
        return Part(self.sensor[idx], self.motor[idx], self.episode[idx])


def _kmeans(x: np.ndarray, k: int, seed: int):
    from sklearn.cluster import KMeans
    return KMeans(k, n_init=4, random_state=seed).fit(x)


def _scaled(part: Part, columns: Callable[[np.ndarray, np.ndarray], np.ndarray]):
    """Features of a reading standardised by the fit part's mean and spread."""
    base = columns(part.sensor, part.motor)
    mu, sd = base.mean(axis=0), base.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    return (base - mu) / sd, (lambda s, m: (columns(s, m) - mu) / sd)


def _both(s: np.ndarray, m: np.ndarray) -> np.ndarray:
    return np.column_stack([np.asarray(s, np.float64).reshape(len(s), -1),
                            np.asarray(m, np.float64).reshape(len(m), -1)])


def _sensor(s: np.ndarray, m: np.ndarray) -> np.ndarray:
    return np.asarray(s, np.float64).reshape(len(s), -1)


def _wall_invariant(s: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The flat wall's invariant ``s cos(theta)`` (its distance, when the wall is flat)."""
    return (np.asarray(s, np.float64)[:, 0] * np.cos(np.asarray(m, np.float64)[:, 0]))[:, None]


def kmeans_of(columns: Callable[[np.ndarray, np.ndarray], np.ndarray]):
    """Candidate: k-means of standardised features of the reading."""
    def fit(part: Part, k: int, seed: int) -> Labeller:
        x, feat = _scaled(part, columns)
        km = _kmeans(x, k, seed)
        return lambda s, m: km.predict(feat(s, m)).astype(np.int64)
    return fit


def gmm_of(factor: int):
    """Candidate: full-covariance Gaussian mixture of standardised (sensor, motor) with
    ``factor`` * k components (more components than groups: a finer partition can score
    higher on an uneven world)."""
    def fit(part: Part, k: int, seed: int) -> Labeller:
        import warnings

        from sklearn.exceptions import ConvergenceWarning
        from sklearn.mixture import GaussianMixture
        x, feat = _scaled(part, _both)
        with warnings.catch_warnings():                 # capped iterations: by design
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm = GaussianMixture(factor * k, covariance_type="full", n_init=1, reg_covar=1e-5,
                                 max_iter=40, tol=1e-3, random_state=seed).fit(x)
        return lambda s, m: gm.predict(feat(s, m)).astype(np.int64)
    return fit


def pca_kmeans(part: Part, k: int, seed: int, dims: int = 8) -> Labeller:
    """Candidate: k-means of the first ``dims`` principal components of standardised readings."""
    x, feat = _scaled(part, _both)
    _, _, vt = np.linalg.svd(x - x.mean(axis=0), full_matrices=False)
    proj = vt[:dims].T
    km = _kmeans(x @ proj, k, seed)
    return lambda s, m: km.predict(feat(s, m) @ proj).astype(np.int64)


def rff_kmeans(part: Part, k: int, seed: int, width: int = 64) -> Labeller:
    """Candidate: k-means of random Fourier features of standardised readings (an RBF kernel
    k-means of bandwidth ~ the readings' spread per dimension / 2)."""
    x, feat = _scaled(part, _both)
    rng = rng_for(seed, 0x2FF)
    w = rng.standard_normal((x.shape[1], width)) * 2.0
    b = rng.uniform(0, 2 * np.pi, width)
    km = _kmeans(np.cos(x @ w + b), k, seed)
    return lambda s, m: km.predict(np.cos(feat(s, m) @ w + b)).astype(np.int64)


def _principal(part: Part):
    """The sensor's first principal axis (its standardised projection), as a feature."""
    x, feat = _scaled(part, _sensor)
    _, _, vt = np.linalg.svd(x - x.mean(axis=0), full_matrices=False)
    axis = vt[0]
    return (lambda s, m: feat(s, m) @ axis)


def _bins(values: np.ndarray, n: int) -> np.ndarray:
    """Inner edges of ``n`` quantile bins of ``values``."""
    return np.unique(np.quantile(values, np.linspace(0, 1, n + 1)[1:-1]))


def quantile_sensor(part: Part, k: int, seed: int) -> Labeller:
    """Candidate: k quantile bins of the sensor's first principal axis."""
    axis = _principal(part)
    edges = _bins(axis(part.sensor, part.motor), k)
    return lambda s, m: np.searchsorted(edges, axis(s, m)).astype(np.int64)


def quantile_grid(part: Part, k: int, seed: int) -> Labeller:
    """Candidate (a motor): the grid of ceil(sqrt(k)) quantile bins of the sensor's first
    principal axis by as many of the motor's first coordinate."""
    axis = _principal(part)
    n = int(np.ceil(np.sqrt(k)))
    es = _bins(axis(part.sensor, part.motor), n)
    em = _bins(np.asarray(part.motor, np.float64)[:, 0], n)
    return lambda s, m: (np.searchsorted(es, axis(s, m)) * (len(em) + 1)
                         + np.searchsorted(em, np.asarray(m, np.float64)[:, 0])).astype(np.int64)


def hdbscan(part: Part, k: int, seed: int) -> Labeller:
    """Candidate: HDBSCAN density clusters of standardised readings (minimum cluster a
    quarter of a group's share); noise and further clusters join their nearest fitted
    reading's cluster among the k largest."""
    from sklearn.cluster import HDBSCAN
    x, feat = _scaled(part, _both)
    lab = HDBSCAN(min_cluster_size=max(5, len(x) // (4 * k)), min_samples=5, copy=True).fit_predict(x)
    keep = largest(np.where(lab >= 0, lab, lab.max(initial=0) + 1), k) if (lab >= 0).any() \
        else np.zeros(len(x), np.int64)
    keep = np.where(lab >= 0, keep, -1)
    if not (keep >= 0).any():
        keep[:] = 0
    ok = keep >= 0
    if (~ok).any():
        keep[~ok] = nearest_label(x[ok], keep[ok], x[~ok])
    return lambda s, m: nearest_label(x, keep, feat(s, m))


def _extend(x: np.ndarray, labels: np.ndarray, feat) -> Labeller:
    return lambda s, m: nearest_label(x, labels, feat(s, m))


def _radius_graph(x: np.ndarray, r: float):
    import scipy.sparse as sp
    from scipy.spatial import cKDTree
    pairs = cKDTree(x).query_pairs(r, output_type="ndarray")
    return sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(x),) * 2)


def radius_clusters(x: np.ndarray, k: int, min_share: float = 0.005) -> np.ndarray:
    """Single-linkage clusters: the largest radius at which >= k components hold ``min_share``
    of the readings each (bisection on a log scale); the k largest components are the
    clusters and every other reading joins its nearest one."""
    from .graphs import components
    lo, hi = np.log(1e-4), np.log(2.0)
    comp = None
    for _ in range(16):
        r = float(np.exp((lo + hi) / 2))
        c = components(_radius_graph(x, r))
        if int((np.bincount(c) >= min_share * len(x)).sum()) >= k:
            comp, lo = c, np.log(r)
        else:
            hi = np.log(r)
    if comp is None:
        comp = components(_radius_graph(x, float(np.exp(lo))))
    lab = largest(comp, k)
    keep = lab >= 0
    if (~keep).any():
        lab[~keep] = nearest_label(x[keep], lab[keep], x[~keep])
    return lab


def radius(part: Part, k: int, seed: int) -> Labeller:
    """Candidate: radius-graph (single-linkage) clustering of standardised readings."""
    x, feat = _scaled(part, _both)
    return _extend(x, radius_clusters(x, k), feat)


def knn_spectral(part: Part, k: int, seed: int) -> Labeller:
    """Candidate: spectral partition of the 10-nearest-neighbour graph of standardised readings
    (the paper's pipeline with "nearby readings" in place of transitions)."""
    import scipy.sparse as sp
    from scipy.spatial import cKDTree
    x, feat = _scaled(part, _both)
    _, idx = cKDTree(x).query(x, k=11)
    rows = np.repeat(np.arange(len(x)), 10)
    w = sp.coo_matrix((np.ones(rows.size), (rows, idx[:, 1:].ravel())),
                      shape=(len(x), len(x))).tocsr()
    return _extend(x, graph_partition(w + w.T, k, seed, x), feat)


def tangent(part: Part, k: int, seed: int, h: float = 0.006, reach: float = 0.03,
            tol: float = 0.004, slope_tol: float = 0.3) -> Labeller:
    """Candidate (one sensor, one motor): a curve tracer.  Each reading gets a local slope
    ds/dm from its neighbours within ``h``; two readings within ``reach`` are linked when each
    lies on the other's local line (within ``tol``) and their slopes agree, so curves that
    cross at different slopes are cut apart; the graph's partition labels them."""
    import scipy.sparse as sp
    from scipy.spatial import cKDTree
    x = np.asarray(part.motor, np.float64)[:, 0]
    y = np.asarray(part.sensor, np.float64)[:, 0]
    pts = np.column_stack([x, y])
    tree = cKDTree(pts)
    near = tree.query_pairs(h, output_type="ndarray")
    a, b = np.concatenate([near[:, 0], near[:, 1]]), np.concatenate([near[:, 1], near[:, 0]])
    dx, dy = x[b] - x[a], y[b] - y[a]
    slope = np.bincount(a, dx * dy, len(x)) / np.maximum(np.bincount(a, dx * dx, len(x)), 1e-12)
    pairs = tree.query_pairs(reach, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[j] - x[i]
    ok = ((np.abs(y[j] - (y[i] + slope[i] * d)) < tol)
          & (np.abs(y[i] - (y[j] - slope[j] * d)) < tol)
          & (np.abs(slope[i] - slope[j]) < slope_tol))
    w = sp.coo_matrix((np.ones(int(ok.sum())), (i[ok], j[ok])), shape=(len(x), len(x))).tocsr()
    labels = graph_partition(w + w.T, k, seed, pts)
    return lambda s, m: nearest_label(pts, labels, _both(np.asarray(m)[:, :1], np.asarray(s)[:, :1]))


def recurring_table(part: Part, min_share: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """(keys, rows) of the readings seen in at least ``min_share`` of the part's episodes."""
    key = row_keys(np.asarray(part.sensor))
    uniq, first, inv = np.unique(key, return_index=True, return_inverse=True)
    ep = np.unique(part.episode, return_inverse=True)[1].astype(np.int64)
    n_ep = int(ep.max()) + 1 if len(ep) else 1
    pairs = np.unique(inv.astype(np.int64).ravel() * n_ep + ep)
    scenes = np.bincount(pairs // n_ep, minlength=len(uniq))
    keep = scenes >= max(2, min_share * n_ep)
    return uniq[keep], np.asarray(part.sensor)[first[keep]]


def _table_labeller(keys: np.ndarray, labels: np.ndarray) -> Labeller:
    """Label of each reading found exactly in ``keys`` (sorted), else 0."""
    def label(s: np.ndarray, m: np.ndarray) -> np.ndarray:
        q = row_keys(np.asarray(s))
        if len(keys) == 0:
            return np.zeros(len(q), np.int64)
        pos = np.clip(np.searchsorted(keys, q), 0, len(keys) - 1)
        return np.where(keys[pos] == q, labels[pos], 0).astype(np.int64)
    return label


def recurring(part: Part, k: int, seed: int) -> Labeller:
    """Candidate (exactly recurring readings): 1 for a patch seen in at least half of the
    episodes (an object's, whichever), 0 otherwise — blind to which object."""
    keys, _ = recurring_table(part)
    return _table_labeller(keys, np.ones(len(keys), np.int64))


def frequency(part: Part, k: int, seed: int) -> Labeller:
    """Candidate (exactly recurring readings): k quantile bins of log(1 + how often the exact
    reading occurs in the fit part); a reading never seen there counts 0."""
    key = row_keys(np.asarray(part.sensor))
    uniq, count = np.unique(key, return_counts=True)
    logc = np.log1p(count.astype(np.float64))
    edges = _bins(logc[np.searchsorted(uniq, key)], k)

    def label(s: np.ndarray, m: np.ndarray) -> np.ndarray:
        q = row_keys(np.asarray(s))
        pos = np.clip(np.searchsorted(uniq, q), 0, len(uniq) - 1)
        c = np.where(uniq[pos] == q, logc[pos], 0.0)
        return np.searchsorted(edges, c).astype(np.int64)
    return label


def shared_values(part: Part, k: int, seed: int, min_shared: int = 2) -> Labeller:
    """Candidate (exactly recurring readings): recurring patches linked when they share at
    least ``min_shared`` sensor values (overlapping views of one texture do; independent
    random textures almost never share one); the k - 1 largest connected components are
    groups 1.., every other reading group 0.  Sensor values alone: no motor, no order."""
    import scipy.sparse as sp
    from .graphs import components
    keys, rows = recurring_table(part)
    n = len(keys)
    if n == 0 or rows.ndim != 2 or rows.shape[1] < 2:
        return _table_labeller(keys, np.zeros(n, np.int64))
    vals = row_keys(rows.reshape(-1, 1))
    owner = np.repeat(np.arange(n), rows.shape[1])
    order = np.argsort(vals, kind="stable")
    vals, owner = vals[order], owner[order]
    start = np.r_[0, np.nonzero(vals[1:] != vals[:-1])[0] + 1]
    size = np.diff(np.r_[start, len(vals)])
    # every pair of patches holding the same value, for values held by 2..64 patches
    pa, pb = [], []
    for m in np.unique(size[(size >= 2) & (size <= 64)]):   # one vectorised pass per group size
        s0 = start[size == m]
        grid = owner[s0[:, None] + np.arange(m)[None, :]]
        iu, ju = np.triu_indices(m, 1)
        pa.append(grid[:, iu].ravel())
        pb.append(grid[:, ju].ravel())
    if pa:
        a, b = np.concatenate(pa), np.concatenate(pb)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        pk, count = np.unique(lo.astype(np.int64) * n + hi, return_counts=True)
        pk = pk[(count >= min_shared) & (pk // n != pk % n)]
        comp = components(sp.coo_matrix((np.ones(len(pk)), (pk // n, pk % n)), shape=(n, n)))
    else:
        comp = np.arange(n)
    return _table_labeller(keys, largest(comp, max(k - 1, 1)) + 1)


def dims(given: Given) -> int:
    """Columns of a single reading (sensor and motor)."""
    n = len(given.train)
    return int(np.asarray(given.train.sensor).reshape(n, -1).shape[1]
               + np.asarray(given.train.motor).reshape(n, -1).shape[1])


def motor_dims(given: Given) -> int:
    """Columns of the motor."""
    return int(np.asarray(given.train.motor).reshape(len(given.train), -1).shape[1])


def recurs(given: Given) -> bool:
    """Readings recur exactly (a discrete sensor): at least 5 % of the train readings are
    seen more than once, as many distinct values as 10 groups' worth (a saturated continuous
    sensor, which repeats one value, does not count)."""
    key = row_keys(np.asarray(given.train.sensor))
    _, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    return bool(np.mean(count[inv.ravel()] > 1) >= 0.05
                and int((count > 1).sum()) >= 10 * max(given.k, 2))


@dataclass(frozen=True)
class Candidate:
    """A static candidate: whether it applies to the readings (by their form, never the
    world's name), its fit, and the most readings it is fitted on."""

    applies: Callable[[Given, bool], bool]
    fit: Callable[[Part, int, int], Labeller]
    cap: int = 8_000
    #: whether the truth-free choice by stability may pick it (see the module's docstring)
    ranked: bool = True


#: the candidates by name; ``applies(given, recurs)`` sees the body and whether readings recur
CANDIDATES: dict[str, Candidate] = {
    "kmeans": Candidate(lambda g, r: True, kmeans_of(_both)),
    "gmm": Candidate(lambda g, r: dims(g) <= 16, gmm_of(1), 4_000),
    "gmm-2k": Candidate(lambda g, r: dims(g) <= 4, gmm_of(2), 2_500),
    "sensor-kmeans": Candidate(lambda g, r: True, kmeans_of(_sensor)),
    "pca-kmeans": Candidate(lambda g, r: dims(g) > 8, pca_kmeans),
    "rff-kmeans": Candidate(lambda g, r: True, rff_kmeans, 4_000),
    "quantile-sensor": Candidate(lambda g, r: True, quantile_sensor, ranked=False),
    "quantile-grid": Candidate(lambda g, r: motor_dims(g) >= 1, quantile_grid, ranked=False),
    "hdbscan": Candidate(lambda g, r: dims(g) <= 16, hdbscan, 3_000),
    "radius": Candidate(lambda g, r: dims(g) <= 4, radius),
    "knn-spectral": Candidate(lambda g, r: dims(g) <= 16, knn_spectral, 2_000),
    "tangent": Candidate(lambda g, r: dims(g) == 2 and motor_dims(g) == 1, tangent, 6_000),
    "wall-invariant": Candidate(lambda g, r: g.form == "continuous" and dims(g) == 2
                                and motor_dims(g) == 1, kmeans_of(_wall_invariant)),
    "frequency": Candidate(lambda g, r: r, frequency, 10 ** 9),
    "recurring": Candidate(lambda g, r: r, recurring, 10 ** 9),
    "shared-values": Candidate(lambda g, r: r, shared_values, 10 ** 9),
}

#: the candidates that read the sensor alone (no motor): the ``@shortcut-sensor`` suite
SENSOR_ONLY = ("sensor-kmeans", "quantile-sensor", "frequency", "recurring", "shared-values")

__all__ = ["CANDIDATES", "SENSOR_ONLY", "Candidate", "Labeller", "Part", "radius_clusters",
           "recurs", "dims", "motor_dims"]
