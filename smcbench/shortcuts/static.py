"""``@shortcut-static``: the strongest clustering of single readings, chosen without truth.

Every candidate labels a step from its own reading (sensor and motor) alone — no order, no
transition, no truth — so none can discover a contingency from how readings change with
action.  The candidates (:data:`CANDIDATES`) are generic models and the known tricks of the
standard worlds: k-means and a full-covariance Gaussian mixture of standardised readings,
k-means of the sensor alone, single-linkage (radius-graph) and k-nearest-neighbour spectral
clusterings of readings, a tangent-consistent curve tracer (readings linked when each lies on
the other's local slope), k-means of the flat wall's invariant ``s cos(theta)``, and, where
readings recur exactly (objects), the "recurring patch vs background" split and the
components of recurring patches that share sensor values (patches of one texture overlap).

Which candidate labels the steps is decided on the train split alone by *stability*, a
standard truth-free model-selection criterion: each candidate is fitted on two disjoint halves
of the train episodes, both fits label a common sample of train readings, and the candidate
whose two labellings agree best (ARI; a partition into fewer than two groups does not count)
wins, ties (to two decimals) going to the finer partition.  The record's ``summary`` names the
chosen candidate and each candidate's stability.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .common import Given, nearest_label, rng_for, row_keys, subsample, unlabelled

LOG = logging.getLogger(__name__)
#: readings each half's fit uses, and the common sample both halves label
FIT_SIZE = 8_000
CHECK_SIZE = 5_000
#: smaller fits for the slow candidates (graph spectra, mixtures), to keep a run in seconds
FIT_CAP = {"knn-spectral": 3_000, "tangent": 8_000, "radius": 8_000, "gmm": 6_000}
#: a candidate's labeller: readings (sensor, motor) -> labels
Labeller = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Part:
    """Single readings of some train steps, with their episode ids (for recurrence counts)."""

    sensor: np.ndarray
    motor: np.ndarray
    episode: np.ndarray

    def take(self, idx: np.ndarray) -> "Part":
        return Part(self.sensor[idx], self.motor[idx], self.episode[idx])


def _kmeans(x: np.ndarray, k: int, seed: int):
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits
    with threadpool_limits(1):
        return KMeans(k, n_init=4, random_state=seed).fit(x)


def _scaled(part: Part, columns: Callable[[np.ndarray, np.ndarray], np.ndarray]):
    """Features of a reading standardised by the fit part's mean and spread."""
    base = columns(part.sensor, part.motor)
    mu, sd = base.mean(axis=0), base.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    return (base - mu) / sd, (lambda s, m: (columns(s, m) - mu) / sd)


def _both(s: np.ndarray, m: np.ndarray) -> np.ndarray:
    return np.column_stack([np.asarray(s, np.float64), np.asarray(m, np.float64)])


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


def gmm(part: Part, k: int, seed: int) -> Labeller:
    """Candidate: full-covariance Gaussian mixture of standardised (sensor, motor)."""
    from sklearn.mixture import GaussianMixture
    from threadpoolctl import threadpool_limits
    x, feat = _scaled(part, _both)
    with threadpool_limits(1):
        gm = GaussianMixture(k, covariance_type="full", n_init=2, reg_covar=1e-5,
                             random_state=seed).fit(x)
    return lambda s, m: gm.predict(feat(s, m)).astype(np.int64)


def _extend(x: np.ndarray, labels: np.ndarray, feat) -> Labeller:
    return lambda s, m: nearest_label(x, labels, feat(s, m))


def _components(x: np.ndarray, radius: float) -> np.ndarray:
    """Connected components of the graph linking readings closer than ``radius``."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree
    pairs = cKDTree(x).query_pairs(radius, output_type="ndarray")
    g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(x), len(x)))
    return connected_components(g, directed=False)[1].astype(np.int64)


def radius_clusters(x: np.ndarray, k: int, min_share: float = 0.005) -> np.ndarray:
    """Single-linkage clusters: the largest radius at which >= k components hold ``min_share``
    of the readings each (bisection on a log scale); the k largest components are the
    clusters and every other reading joins its nearest one."""
    lo, hi = np.log(1e-4), np.log(2.0)
    comp = None
    for _ in range(16):
        r = float(np.exp((lo + hi) / 2))
        c = _components(x, r)
        if int((np.bincount(c) >= min_share * len(x)).sum()) >= k:
            comp, lo = c, np.log(r)
        else:
            hi = np.log(r)
    if comp is None:
        comp = _components(x, float(np.exp(lo)))
    sizes = np.bincount(comp)
    top = np.argsort(-sizes, kind="stable")[:k]
    remap = np.full(len(sizes), -1, np.int64)
    remap[top] = np.arange(len(top))
    lab = remap[comp]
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

    from ..partition import spectral_partition
    x, feat = _scaled(part, _both)
    _, idx = cKDTree(x).query(x, k=11)
    rows = np.repeat(np.arange(len(x)), 10)
    w = sp.coo_matrix((np.ones(rows.size), (rows, idx[:, 1:].ravel())),
                      shape=(len(x), len(x))).tocsr()
    return _extend(x, spectral_partition(w + w.T, k, seed), feat)


def tangent(part: Part, k: int, seed: int, h: float = 0.006, reach: float = 0.03,
            tol: float = 0.004, slope_tol: float = 0.3) -> Labeller:
    """Candidate (one sensor, one motor): a curve tracer.  Each reading gets a local slope
    ds/dm from its neighbours within ``h``; two readings within ``reach`` are linked when each
    lies on the other's local line (within ``tol``) and their slopes agree, so curves that
    cross at different slopes are cut apart; the graph's spectral partition labels them."""
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    from ..partition import spectral_partition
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
    w = w + w.T + sp.identity(len(x), format="csr") * 1e-6
    labels = spectral_partition(w, k, seed)
    return lambda s, m: nearest_label(pts, labels, _both(np.asarray(m)[:, :1], np.asarray(s)[:, :1]))


def _recurring_table(part: Part, min_share: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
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
        q = row_keys(np.asarray(s, dtype=np.asarray(s).dtype))
        if len(keys) == 0:
            return np.zeros(len(q), np.int64)
        pos = np.clip(np.searchsorted(keys, q), 0, len(keys) - 1)
        return np.where(keys[pos] == q, labels[pos], 0).astype(np.int64)
    return label


def recurring(part: Part, k: int, seed: int) -> Labeller:
    """Candidate (exactly recurring readings): 1 for a patch seen in at least half of the
    episodes (an object's, whichever), 0 otherwise — blind to which object."""
    keys, _ = _recurring_table(part)
    return _table_labeller(keys, np.ones(len(keys), np.int64))


def shared_values(part: Part, k: int, seed: int, min_shared: int = 2) -> Labeller:
    """Candidate (exactly recurring readings): recurring patches linked when they share at
    least ``min_shared`` sensor values (overlapping views of one texture do; independent
    random textures almost never share one); the k - 1 largest connected components are
    groups 1.., every other reading group 0.  Sensor values alone: no motor, no order."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    keys, rows = _recurring_table(part)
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
        g = sp.coo_matrix((np.ones(len(pk)), (pk // n, pk % n)), shape=(n, n))
        comp = connected_components(g, directed=False)[1]
    else:
        comp = np.arange(n)
    sizes = np.bincount(comp)
    top = np.argsort(-sizes, kind="stable")[:max(k - 1, 1)]
    remap = np.zeros(len(sizes), np.int64)
    remap[top] = np.arange(1, len(top) + 1)
    return _table_labeller(keys, remap[comp])


#: the candidates, by name: (applies to these readings?, fit)
CANDIDATES: dict[str, tuple[Callable[[Given], bool], Callable[[Part, int, int], Labeller]]] = {
    "kmeans": (lambda g: True, kmeans_of(_both)),
    "gmm": (lambda g: _dims(g) <= 16, gmm),
    "sensor-kmeans": (lambda g: True, kmeans_of(_sensor)),
    "radius": (lambda g: _dims(g) <= 4, radius),
    "knn-spectral": (lambda g: _dims(g) <= 16, knn_spectral),
    "tangent": (lambda g: _dims(g) == 2, tangent),
    "wall-invariant": (lambda g: g.world == "wall", kmeans_of(_wall_invariant)),
    "recurring": (lambda g: _recurs(g), recurring),
    "shared-values": (lambda g: _recurs(g), shared_values),
}


def _dims(given: Given) -> int:
    return int(np.asarray(given.train.sensor).reshape(len(given.train), -1).shape[1]
               + np.asarray(given.train.motor).reshape(len(given.train), -1).shape[1])


def _recurs(given: Given) -> bool:
    """Readings recur exactly (a discrete sensor): at least 5 % of the train readings are
    seen more than once, as many distinct values as 10 groups' worth (a saturated continuous
    sensor, which repeats one value, does not count)."""
    key = row_keys(np.asarray(given.train.sensor))
    _, inv, count = np.unique(key, return_inverse=True, return_counts=True)
    return bool(np.mean(count[inv.ravel()] > 1) >= 0.05
                and int((count > 1).sum()) >= 10 * max(given.k, 2))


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


def stability(given: Given, names: tuple[str, ...] | None = None
              ) -> tuple[str, dict[str, float], Labeller]:
    """(chosen candidate, stability of each, the chosen one's labeller fitted on half A), over
    the candidates ``names`` (default all) that apply to the readings."""
    from ..metrics import ari
    tr = given.train
    whole = _recurs(given)
    part = Part(np.asarray(tr.sensor), np.asarray(tr.motor), np.asarray(tr.episode))
    a_idx, b_idx = halves(part.episode, given.seed, whole)
    a_idx = _sample(a_idx, FIT_SIZE, given.seed, 0xA1, whole, part.episode)
    b_idx = _sample(b_idx, FIT_SIZE, given.seed, 0xB2, whole, part.episode)
    check = part.take(subsample(len(part.sensor), given.seed, CHECK_SIZE, tag=0xC3))
    scores: dict[str, float] = {}
    fitted: dict[str, Labeller] = {}
    rank: list[tuple[float, int, int, str]] = []
    for order, (name, (applies, fit)) in enumerate(CANDIDATES.items()):
        if (names is not None and name not in names) or not applies(given):
            continue
        t0 = time.perf_counter()
        cap = FIT_CAP.get(name, FIT_SIZE)
        ia, ib = (i if len(i) <= cap or whole else i[subsample(len(i), given.seed, cap, 0xD4)]
                  for i in (a_idx, b_idx))
        la = fit(part.take(ia), given.k, given.seed)
        lb = fit(part.take(ib), given.k, given.seed)
        LOG.debug("candidate %s fitted twice in %.1f s", name, time.perf_counter() - t0)
        ya, yb = la(check.sensor, check.motor), lb(check.sensor, check.motor)
        groups = min(len(np.unique(ya)), len(np.unique(yb)))
        score = float(ari(ya, yb)) if groups >= 2 else -1.0
        scores[name] = round(score, 4)
        fitted[name] = la
        rank.append((round(score, 2), groups, -order, name))
    best = max(rank)[3]
    return best, scores, fitted[best]


def static(given: Given, names: tuple[str, ...] | None = None) -> dict[str, Any]:
    """``@shortcut-static``: every step labelled by the most stable single-reading clustering
    (of the candidates ``names``, default all)."""
    if given.k < 2:
        return unlabelled(given)
    best, scores, label = stability(given, names)
    out = {"labels_train": label(np.asarray(given.train.sensor), np.asarray(given.train.motor)),
           "labels_test": label(np.asarray(given.test.sensor), np.asarray(given.test.motor))}
    out["summary"] = {"candidate": best, **{f"stability.{k}": v for k, v in scores.items()}}
    return out


#: the candidates that read the sensor alone (no motor): the ``@shortcut-sensor`` suite
SENSOR_ONLY = ("sensor-kmeans", "recurring", "shared-values")

__all__ = ["CANDIDATES", "SENSOR_ONLY", "Part", "static", "stability", "radius_clusters", "halves"]
