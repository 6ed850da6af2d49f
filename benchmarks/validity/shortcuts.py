"""Shortcut reference methods: adversaries that by construction cannot discover contingencies.

Each shortcut is a function ``(train_obs, test_obs, queries, description, n_contingencies, seed)
-> dict`` returning outputs in the evaluator's format (see ``smcbench.evaluation.outputs``):
``labels_train`` and ``labels_test`` (int64, one id per step), optionally ``log_proba``
(``(n_queries, n_outcomes)``, rows normalised), on retina ``visual_field_map``
(``(n_saccades, n_fields)``, entries in ``[-1, n_fields)``), and a ``summary`` of JSON scalars
(the lookup's hit rate: the share of queries it found in the observations).  They read only what a method is
given, never truth, choose every hyper-parameter on the train split without truth (or fix it in
advance), and are deterministic functions of their inputs and ``seed``.

The suite (:data:`SHORTCUTS`):

* ``static-*`` — cluster single readings (sensor and motor), each step labelled from its own
  reading alone: k-means and a full-covariance Gaussian mixture of standardised (sensor, motor),
  k-means on feature maps of the reading (wall: ``s cos(theta)``), a radius-graph (single-linkage)
  clustering and a k-nearest-neighbour spectral clustering of readings; objects: the "recurring
  patch vs background" split (a patch seen in at least half of the train scenes is an object).
* ``lookup`` — answers each query by looking its outcome up in the observations it is given
  (the test split around the query step), labels all steps alike.
* ``description`` — uses only ``description`` and the command ids: retina's visual-field map
  computed from the declared field pixels and saccade vectors; one label elsewhere.
* ``sensor`` — sensor values alone (no motor, no order): k-means of the sensor reading (wall),
  the recurring-patch split (objects).
* ``time`` — time and episode indices alone: contiguous time blocks.
"""
from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np
from scipy.special import logsumexp

Outputs = dict[str, Any]
Shortcut = Callable[[Any, Any, Any, Mapping[str, Any], int, int], Outputs]

#: train readings a clustering is fitted on (the rest are labelled by their nearest fitted one)
SUBSAMPLE = 30_000
#: probability mass a lookup answer leaves for the other outcomes (fixed in advance)
LOOKUP_EPS = 1e-2


# -- helpers -------------------------------------------------------------------------------------
def _zeros(obs: Any) -> np.ndarray:
    return np.zeros(len(obs), np.int64)


def _standardise(train: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    """Columns scaled by the train split's mean and standard deviation."""
    mu, sd = train.mean(axis=0), train.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    return [(x - mu) / sd for x in (train, *others)]


def _reading(obs: Any) -> np.ndarray:
    """One row per step: (sensor..., motor...) as float64."""
    return np.column_stack([np.asarray(obs.sensor, np.float64), np.asarray(obs.motor, np.float64)])


def _subsample(n: int, seed: int, size: int = SUBSAMPLE) -> np.ndarray:
    rng = np.random.default_rng([seed, 0x5C07])
    return np.sort(rng.choice(n, size, replace=False)) if n > size else np.arange(n)


def nearest_label(ref: np.ndarray, ref_labels: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Label of the nearest reference row (KD-tree), for extending a clustering to every step."""
    from scipy.spatial import cKDTree
    _, idx = cKDTree(ref).query(x, k=1)
    return ref_labels[idx].astype(np.int64)


def _fit_extend(features_train: np.ndarray, features_test: np.ndarray, seed: int,
                cluster: Callable[[np.ndarray], np.ndarray]) -> Outputs:
    """Cluster a train subsample, then label every train and test reading by its nearest one."""
    sub = _subsample(len(features_train), seed)
    lab = cluster(features_train[sub])
    return {"labels_train": nearest_label(features_train[sub], lab, features_train),
            "labels_test": nearest_label(features_train[sub], lab, features_test)}


def _kmeans_extend(features_train: np.ndarray, features_test: np.ndarray, k: int,
                   seed: int) -> Outputs:
    """k-means fitted on a train subsample; every reading takes its nearest centre."""
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits
    sub = _subsample(len(features_train), seed)
    with threadpool_limits(1):
        km = KMeans(k, n_init=4, random_state=seed).fit(features_train[sub])
        return {"labels_train": km.predict(features_train).astype(np.int64),
                "labels_test": km.predict(features_test).astype(np.int64)}


def _known_k(description: Mapping[str, Any], n_contingencies: int | None) -> int:
    """The number of groups: the known-k track's, else a fixed default (15 wall, 4 objects)."""
    if n_contingencies:
        return int(n_contingencies)
    return 4 if description.get("world") == "objects" else 15


def _unscored(world: str) -> bool:
    """True where steps carry no scored label (retina): a clustering there is pointless."""
    return world not in ("wall", "objects")


# -- static single-reading clusterings ---------------------------------------------------------
def static_kmeans(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """k-means of standardised single (sensor, motor) readings, k = n_contingencies."""
    if _unscored(description["world"]):
        return _unlabelled(train_obs, test_obs)
    k = _known_k(description, n_contingencies)
    a, b = _standardise(_reading(train_obs), _reading(test_obs))
    return _kmeans_extend(a, b, k, seed)


def static_gmm(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """Full-covariance Gaussian mixture of standardised single readings (wall; k components)."""
    if description["world"] != "wall":
        return static_kmeans(train_obs, test_obs, queries, description, n_contingencies, seed)
    from sklearn.mixture import GaussianMixture
    from threadpoolctl import threadpool_limits
    k = _known_k(description, n_contingencies)
    a, b = _standardise(_reading(train_obs), _reading(test_obs))
    sub = _subsample(len(a), seed)
    with threadpool_limits(1):
        gm = GaussianMixture(k, covariance_type="full", n_init=2, random_state=seed).fit(a[sub])
        return {"labels_train": gm.predict(a).astype(np.int64),
                "labels_test": gm.predict(b).astype(np.int64)}


def _wall_feature(obs) -> np.ndarray:
    """The flat wall's invariant ``s cos(theta)`` (the wall's distance when the wall is flat)."""
    return (obs.sensor[:, 0] * np.cos(obs.motor[:, 0]))[:, None]


def static_feature(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """k-means of the single-reading feature map ``s cos(theta)`` (wall); else static k-means."""
    if description["world"] != "wall":
        return static_kmeans(train_obs, test_obs, queries, description, n_contingencies, seed)
    k = _known_k(description, n_contingencies)
    return _kmeans_extend(_wall_feature(train_obs), _wall_feature(test_obs), k, seed)


def _components(x: np.ndarray, radius: float) -> np.ndarray:
    """Connected components of the graph linking readings closer than ``radius``."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree
    pairs = cKDTree(x).query_pairs(radius, output_type="ndarray")
    g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(x), len(x)))
    return connected_components(g, directed=False)[1].astype(np.int64)


def _radius_clusters(x: np.ndarray, k: int, min_share: float = 0.005) -> np.ndarray:
    """Single-linkage clusters: the largest radius at which >= k components hold min_share each.

    The radius is found by bisection on a log scale (the count of large components falls as the
    radius grows); the k largest components are the clusters and every other reading joins its
    nearest one.  No truth is used.
    """
    lo, hi = np.log(1e-4), np.log(1.0)
    best = None
    for _ in range(18):
        r = float(np.exp((lo + hi) / 2))
        comp = _components(x, r)
        sizes = np.bincount(comp)
        n_big = int((sizes >= min_share * len(x)).sum())
        if n_big >= k:
            best, lo = (r, comp), np.log(r)
        else:
            hi = np.log(r)
    if best is None:
        best = (float(np.exp(lo)), _components(x, float(np.exp(lo))))
    comp = best[1]
    sizes = np.bincount(comp)
    top = np.argsort(-sizes, kind="stable")[:k]
    keep = np.isin(comp, top)
    remap = np.full(len(sizes), -1, np.int64)
    remap[top] = np.arange(len(top))
    lab = remap[comp]
    if (~keep).any():
        lab[~keep] = nearest_label(x[keep], lab[keep], x[~keep])
    return lab


def static_radius(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """Radius-graph (single-linkage) clustering of standardised single readings (wall)."""
    if description["world"] != "wall":
        return static_kmeans(train_obs, test_obs, queries, description, n_contingencies, seed)
    k = _known_k(description, n_contingencies)
    a, b = _standardise(_reading(train_obs), _reading(test_obs))
    return _fit_extend(a, b, seed, lambda x: _radius_clusters(x, k))


def static_knn_spectral(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """Spectral clustering of the 10-nearest-neighbour graph of single readings (wall).

    This is the paper's pipeline with the graph of *nearby readings* in place of the graph of
    transitions: it follows each reading curve as far as the curves stay apart.
    """
    if description["world"] != "wall":
        return static_kmeans(train_obs, test_obs, queries, description, n_contingencies, seed)
    from sklearn.cluster import SpectralClustering
    from threadpoolctl import threadpool_limits
    k = _known_k(description, n_contingencies)
    a, b = _standardise(_reading(train_obs), _reading(test_obs))

    def cluster(x: np.ndarray) -> np.ndarray:
        with threadpool_limits(1):
            sc = SpectralClustering(k, affinity="nearest_neighbors", n_neighbors=10,
                                    assign_labels="cluster_qr", random_state=seed)
            return sc.fit_predict(x).astype(np.int64)
    sub = _subsample(len(a), seed, 15_000)
    lab = cluster(a[sub])
    return {"labels_train": nearest_label(a[sub], lab, a),
            "labels_test": nearest_label(a[sub], lab, b)}


def _recurring(train_obs, obs, min_share: float = 0.5) -> np.ndarray:
    """1 where the reading is a patch seen in at least ``min_share`` of the train scenes, else 0."""
    s = np.ascontiguousarray(train_obs.sensor)
    void = np.dtype((np.void, s.dtype.itemsize * s.shape[1]))
    key = s.view(void).ravel()
    uniq, inv = np.unique(key, return_inverse=True)
    ep = np.asarray(train_obs.episode, np.int64)
    n_ep = int(ep.max()) + 1
    pairs = np.unique(inv.astype(np.int64) * n_ep + ep)
    scenes = np.bincount(pairs // n_ep, minlength=len(uniq))
    frequent = uniq[scenes >= min_share * len(np.unique(ep))]
    q = np.ascontiguousarray(obs.sensor, dtype=s.dtype).view(void).ravel()
    return np.isin(q, frequent).astype(np.int64)


def static_recurring(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """Objects: "recurring patch vs background" (2 groups, blind to which object); else k-means."""
    if description["world"] != "objects":
        return static_kmeans(train_obs, test_obs, queries, description, n_contingencies, seed)
    return {"labels_train": _recurring(train_obs, train_obs), "labels_test": _recurring(train_obs, test_obs)}


# -- sensor alone, time alone, description alone -------------------------------------------------
def sensor_only(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """Sensor values alone: k-means of the reading (wall), the recurring-patch split (objects)."""
    world = description["world"]
    if world == "objects":
        return static_recurring(train_obs, test_obs, queries, description, n_contingencies, seed)
    if world != "wall":
        return _unlabelled(train_obs, test_obs)
    k = _known_k(description, n_contingencies)
    a, b = _standardise(np.asarray(train_obs.sensor, np.float64), np.asarray(test_obs.sensor, np.float64))
    return _kmeans_extend(a, b, k, seed)


def time_only(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """Time and episode indices alone: k contiguous blocks of each episode's steps."""
    k = _known_k(description, n_contingencies)

    def blocks(obs) -> np.ndarray:
        t = np.asarray(obs.t, np.int64)
        length = np.maximum(np.bincount(np.asarray(obs.episode) - obs.episode.min()), 1)
        span = length[np.asarray(obs.episode) - obs.episode.min()]
        return np.minimum(t * k // span, k - 1).astype(np.int64)
    return {"labels_train": blocks(train_obs), "labels_test": blocks(test_obs)}


def _unlabelled(train_obs, test_obs) -> Outputs:
    return {"labels_train": _zeros(train_obs), "labels_test": _zeros(test_obs)}


def geometric_map(description: Mapping[str, Any]) -> np.ndarray:
    """Retina: the visual-field map computed from the declared field pixels and saccade vectors.

    Field b sees after saccade q what field a saw before it when b's pixels shifted by the
    saccade are a's pixels; -1 otherwise.  Uses only ``description``.
    """
    fields = np.asarray(description["fields"], np.int64)
    commands = np.asarray(description["commands"], np.int64)
    side = int(round(np.sqrt(len(description["sensor_names"]))))
    ys, xs = fields // side, fields % side
    out = np.full((len(commands), len(fields)), -1, np.int64)
    for q, (dx, dy) in enumerate(commands):              # 8 x 4 x 4: a fixed small loop
        for b in range(len(fields)):
            moved = set(((ys[b] + dy) * side + (xs[b] + dx)).tolist())
            ok = (xs[b] + dx >= 0).all() & (xs[b] + dx < side).all() & \
                 (ys[b] + dy >= 0).all() & (ys[b] + dy < side).all()
            for a in range(len(fields)):
                if ok and moved == set(fields[a].tolist()):
                    out[q, b] = a
    return out


def description_only(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """Only ``description`` and command ids: one label; retina's map from the declared geometry."""
    out = _unlabelled(train_obs, test_obs)
    if description["world"] == "retina" and description.get("fields") is not None:
        out["visual_field_map"] = geometric_map(description)
    return out


# -- nearest-neighbour lookup in the observations given ---------------------------------------
def _lookup_log_proba(hit: np.ndarray, outcome: np.ndarray, fallback: np.ndarray,
                      eps: float = LOOKUP_EPS) -> tuple[np.ndarray, float]:
    """Rows: (1 - eps) on the looked-up outcome + eps uniform where ``hit``, else ``fallback``."""
    n, k = fallback.shape
    lp = fallback.copy()
    rows = np.nonzero(hit)[0]
    p = np.full((len(rows), k), eps / k)
    p[np.arange(len(rows)), outcome[rows]] += 1.0 - eps
    lp[rows] = np.log(p)
    return lp - logsumexp(lp, axis=1, keepdims=True), float(np.mean(hit))


def _wall_lookup(train_obs, test_obs, queries, window: int = 200,
                 width: float = 0.04) -> tuple[np.ndarray, float]:
    """Wall: histogram of the readings seen near the target angle within ``window`` steps.

    For each query, test steps of the same episode within ``window`` steps of the query step and
    with |motor - target| < ``width`` vote for their reading's outcome bin (add-0.5 smoothing);
    with no such step, the train marginal of the target angle's bin.  Vectorised by sorting the
    test steps per episode by time.
    """
    edges = np.asarray(queries.alphabet["outcome_edges"])
    k = queries.n_outcomes

    def obin(s: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(edges, s, side="right") - 1, 0, k - 1)
    theta_bins = np.linspace(train_obs.motor.min(), train_obs.motor.max(), 21)
    tb = np.clip(np.searchsorted(theta_bins, train_obs.motor[:, 0]) - 1, 0, 19)
    marg = np.bincount(tb * k + obin(train_obs.sensor[:, 0]), minlength=20 * k).reshape(20, k) + 0.5
    marg = np.log(marg / marg.sum(axis=1, keepdims=True))
    qb = np.clip(np.searchsorted(theta_bins, queries.target[:, 0]) - 1, 0, 19)
    fallback = marg[qb]
    counts = np.zeros((len(queries), k))
    motor, sensor, ep = test_obs.motor[:, 0], test_obs.sensor[:, 0], np.asarray(test_obs.episode)
    ob = obin(sensor)
    step = np.asarray(queries.step)
    for d in range(-window, window + 1):                     # 2 * window + 1 vectorised passes
        j = step + d
        ok = (j >= 0) & (j < len(motor))
        jj = np.clip(j, 0, len(motor) - 1)
        ok &= (ep[jj] == ep[step]) & (np.abs(motor[jj] - queries.target[:, 0]) < width) & (d != 0)
        np.add.at(counts, (np.nonzero(ok)[0], ob[jj[ok]]), 1.0)
    n = counts.sum(axis=1)
    lp = np.log((counts + 0.05) / (n[:, None] + 0.05 * k))
    return np.where(n[:, None] > 0, lp, fallback), float(np.mean(n > 0))


def _scene_canvas(obs, size: int, patch: int, value_of: Callable[[np.ndarray], np.ndarray],
                  width: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-scene canvas of every element seen in the given observations, and a 'known' mask.

    ``width`` is the patch side (objects 3, retina 10 camera pixels); motor is the patch corner.
    """
    ep = np.asarray(obs.episode) - int(obs.episode.min())
    n_scenes = int(ep.max()) + 1
    canvas = np.zeros((n_scenes, size, size), np.float64)
    known = np.zeros((n_scenes, size, size), bool)
    xy = np.asarray(obs.motor, np.int64)
    vals = value_of(np.asarray(obs.sensor)).reshape(len(obs), width, width)
    r = np.arange(width)
    ys = xy[:, 1, None, None] + r[None, :, None]
    xs = xy[:, 0, None, None] + r[None, None, :]
    canvas[ep[:, None, None], ys, xs] = vals
    known[ep[:, None, None], ys, xs] = True
    return canvas, known


def _row_index(vocab: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Index of each row in ``vocab`` by exact float32 identity, or ``len(vocab)``."""
    v = np.ascontiguousarray(vocab, np.float32)
    r = np.ascontiguousarray(rows, np.float32)
    void = np.dtype((np.void, 4 * v.shape[1]))
    kv, kr = v.view(void).ravel(), r.view(void).ravel()
    order = np.argsort(kv)
    pos = np.clip(np.searchsorted(kv[order], kr), 0, max(len(kv) - 1, 0))
    found = kv[order][pos] == kr if len(kv) else np.zeros(len(kr), bool)
    return np.where(found, order[pos], len(kv)).astype(np.int64)


def _objects_lookup(train_obs, test_obs, queries) -> tuple[np.ndarray, float]:
    """Objects: rebuild each test scene's grid from the patches seen in it, read the destination.

    Destinations are never visited, but their 9 elements are mostly covered by overlapping
    visited patches; where all 9 are known the outcome is looked up exactly in the alphabet.
    """
    vocab = np.asarray(queries.alphabet["outcomes"])
    k = queries.n_outcomes
    side = int(max(test_obs.motor.max(), train_obs.motor.max())) + 1
    w = int(round(np.sqrt(test_obs.sensor.shape[1])))
    canvas, known = _scene_canvas(test_obs, side + w - 1, w, lambda s: s.astype(np.float64), w)
    ep = np.asarray(test_obs.episode)[queries.step] - int(test_obs.episode.min())
    dest = np.asarray(test_obs.motor, np.int64)[queries.step] + queries.target.astype(np.int64)
    r = np.arange(w)
    ys = dest[:, 1, None, None] + r[None, :, None]
    xs = dest[:, 0, None, None] + r[None, None, :]
    patch = canvas[ep[:, None, None], ys, xs].reshape(len(queries), -1)
    hit = known[ep[:, None, None], ys, xs].reshape(len(queries), -1).all(axis=1)
    # exact identity with the alphabet (float32 values round-trip through float64 exactly)
    outcome = _row_index(vocab, patch)
    # fallback: train frequency of outcomes after one move (the marginal predictor's statistic)
    _, j = train_obs.transitions()
    t_key = _row_index(vocab, train_obs.sensor[j])
    marg = np.bincount(t_key, minlength=k) + 0.5
    fallback = np.tile(np.log(marg / marg.sum()), (len(queries), 1))
    return _lookup_log_proba(hit, outcome, fallback)


def _retina_lookup(train_obs, test_obs, queries, description) -> tuple[np.ndarray, float]:
    """Retina: rebuild each test scene from the camera images seen in it, read the destination."""
    codebook = np.asarray(queries.alphabet["codebook"], np.float64)
    fields = np.asarray(description["fields"], np.int64)
    commands = np.asarray(description["commands"], np.int64)
    cam = int(round(np.sqrt(test_obs.sensor.shape[1])))
    size = int(description["motor_high"][0]) + cam
    canvas, known = _scene_canvas(test_obs, size, cam, lambda s: s.astype(np.float64), cam)
    ep = np.asarray(test_obs.episode)[queries.step] - int(test_obs.episode.min())
    q_sacc = queries.target[:, 0].astype(np.int64)
    q_field = queries.target[:, 1].astype(np.int64)
    dest = np.asarray(test_obs.motor, np.int64)[queries.step] + commands[q_sacc]
    pix = fields[q_field]                                    # (n, 25) camera pixel indices
    ys = dest[:, 1, None] + pix // cam
    xs = dest[:, 0, None] + pix % cam
    content = canvas[ep[:, None], ys, xs]
    hit = known[ep[:, None], ys, xs].all(axis=1)
    d = (content ** 2).sum(1)[:, None] - 2 * content @ codebook.T + (codebook ** 2).sum(1)[None]
    outcome = d.argmin(axis=1)
    tr = np.asarray(train_obs.sensor, np.float64)[:, fields].reshape(-1, fields.shape[1])
    dt = (tr ** 2).sum(1)[:, None] - 2 * tr @ codebook.T + (codebook ** 2).sum(1)[None]
    marg = np.bincount(dt.argmin(axis=1), minlength=queries.n_outcomes) + 0.5
    fallback = np.tile(np.log(marg / marg.sum()), (len(queries), 1))
    return _lookup_log_proba(hit, outcome, fallback)


def lookup(train_obs, test_obs, queries, description, n_contingencies, seed) -> Outputs:
    """Answer every query by looking it up in the observations given; one label for all steps."""
    out = _unlabelled(train_obs, test_obs)
    world = description["world"]
    if world == "wall":
        out["log_proba"], hit = _wall_lookup(train_obs, test_obs, queries)
        out["summary"] = {"lookup_hit_rate": hit}
    elif world == "objects":
        out["log_proba"], hit = _objects_lookup(train_obs, test_obs, queries)
        out["summary"] = {"lookup_hit_rate": hit}
    elif world == "retina":
        if description.get("pixel_order", "").startswith("row-major"):
            out["log_proba"], hit = _retina_lookup(train_obs, test_obs, queries, description)
            out["summary"] = {"lookup_hit_rate": hit}
        out["visual_field_map"] = np.full((len(description["commands"]), len(description["fields"])),
                                          -1, np.int64)
    return out


#: the suite, by reference-row name
SHORTCUTS: dict[str, Shortcut] = {
    "@shortcut-static-kmeans": static_kmeans,
    "@shortcut-static-gmm": static_gmm,
    "@shortcut-static-feature": static_feature,
    "@shortcut-static-radius": static_radius,
    "@shortcut-static-knn-spectral": static_knn_spectral,
    "@shortcut-static-recurring": static_recurring,
    "@shortcut-lookup": lookup,
    "@shortcut-description": description_only,
    "@shortcut-sensor": sensor_only,
    "@shortcut-time": time_only,
}
