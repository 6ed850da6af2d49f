"""Discretisers: the sensorimotor experience as discrete states (the toolkit's first step).

* :class:`KMeansStates` — k-means on standardised ``(sensor, motor)`` (the wall; K = 430 in the
  paper); :class:`MiniBatchStates`, the same at 1e7 steps x 50,000 states;
* :class:`PatchStates` — exact patch identity, optionally the paper's "salient" subsample (the
  objects);
* :func:`field_codebook` and :func:`encode_fields` — a codebook of receptive-field contents shared
  by the fields (the retina).

Each is fitted on train and applied to any split; an unseen reading gets state -1 where a
discretiser cannot place it.  :mod:`smcbench.graph` counts transitions between the states.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["sensorimotor_features", "KMeansStates", "MiniBatchStates", "PatchStates",
           "field_contents", "field_codebook", "encode_fields", "rows_as_void",
           "sensorimotor_form", "precompute_states", "DEFAULT_N_STATES", "DEFAULT_N_CODES"]

#: the paper's discretisation sizes: k-means states of the wall, codes of the retina's fields
DEFAULT_N_STATES = 430
DEFAULT_N_CODES = 10


def sensorimotor_form(description: dict) -> str:
    """The body's form: ``"fields"`` (receptive fields listed), ``"pixels"`` (a count of
    command ids and of pixels, nothing of their geometry), ``"continuous"`` (no discrete
    command set), else ``"patches"`` (discrete displacements between sensor positions)."""
    if description.get("fields") is not None:
        return "fields"
    if description.get("commands") is None and description.get("n_commands") is not None:
        return "pixels"
    if description.get("commands") is None:
        return "continuous"
    return "patches"


# -- small and exact ---------------------------------------------------------------------------------
def sensorimotor_features(obs) -> np.ndarray:
    """``(sensor, motor)`` per step as one float64 matrix."""
    return np.hstack([obs.sensor.reshape(len(obs), -1), obs.motor.reshape(len(obs), -1)]).astype(np.float64)


def _fitted_kmeans(centres: np.ndarray, labels: np.ndarray, **params):
    """A fitted ``sklearn`` KMeans holding exactly ``centres`` and ``labels``: fitted on the
    centres themselves (sklearn sets up its own state), then given the stored results, so that
    ``predict`` is the same call on the same centres as on the KMeans that produced them."""
    from sklearn.cluster import KMeans
    km = KMeans(len(centres), init=centres, n_init=1, max_iter=1, **params).fit(centres)
    km.cluster_centers_ = np.array(centres, dtype=np.float64)
    km.labels_ = labels
    return km


@dataclass
class KMeansStates:
    """k-means discretisation of standardised features (fit on train, applied to any split).

    ``fit`` first looks the result up in the evaluator's store of precomputed results
    (:mod:`smcbench.precomputed`, keyed by the standardised features and every parameter), and
    computes it on a miss; ``cached_`` says which.  ``transform`` looks up the assignment of
    the very features it is given the same way (the evaluator stores those of an instance's
    splits, :func:`precompute_states`).  On hits scikit-learn is never imported: a method's
    sandboxed process then starts in a fraction of the time.  ``save()`` writes the fit.
    """

    n_states: int = DEFAULT_N_STATES
    seed: int = 0
    n_init: int = 1
    max_iter: int = 100

    def fit(self, features: np.ndarray) -> "KMeansStates":
        from . import precomputed
        self.mean_ = features.mean(axis=0)
        self.scale_ = features.std(axis=0)
        self.scale_[self.scale_ == 0] = 1.0
        z = (features - self.mean_) / self.scale_
        self.key_ = precomputed.key("kmeans-states", {"n_states": self.n_states, "seed": self.seed,
                                                      "n_init": self.n_init,
                                                      "max_iter": self.max_iter}, z)
        hit = precomputed.load(self.key_, ("centres", "labels"))
        self._kmeans = None
        self.cached_ = hit is not None and hit["centres"].shape == (self.n_states, z.shape[1]) \
            and hit["labels"].shape == (len(z),)
        if self.cached_:
            self._stored = (hit["centres"], hit["labels"].astype(np.int32))
            self.states_ = self._stored[1].astype(np.int64)
        else:
            from sklearn.cluster import KMeans
            self._kmeans = KMeans(self.n_states, n_init=self.n_init, max_iter=self.max_iter,
                                  random_state=self.seed).fit(z)
            self.states_ = self._kmeans.labels_.astype(np.int64)
        return self

    @property
    def kmeans_(self):
        """The fitted ``sklearn`` KMeans (built from the stored centres on first use after a
        store hit: the same ``predict`` on the same centres)."""
        if self._kmeans is None:
            self._kmeans = _fitted_kmeans(*self._stored, random_state=self.seed)
        return self._kmeans

    def save(self) -> None:
        """Write this fit to the precomputed store (the evaluator's data preparation)."""
        from . import precomputed
        precomputed.save(self.key_, {"centres": self.kmeans_.cluster_centers_,
                                     "labels": self.kmeans_.labels_})

    def _transform_key(self, z: np.ndarray) -> str:
        from . import precomputed
        return precomputed.key("kmeans-transform", {"states": self.key_}, z)

    def transform(self, features: np.ndarray) -> np.ndarray:
        from . import precomputed
        z = (features - self.mean_) / self.scale_
        hit = precomputed.load(self._transform_key(z), ("labels",))
        if hit is not None and hit["labels"].shape == (len(z),):
            return hit["labels"].astype(np.int64)
        return self.kmeans_.predict(z).astype(np.int64)

    def save_transform(self, features: np.ndarray) -> None:
        """Write the assignment of ``features`` to the store (the evaluator's preparation of an
        instance's splits): ``transform`` then reads it instead of computing it."""
        from . import precomputed
        z = (features - self.mean_) / self.scale_
        precomputed.save(self._transform_key(z), {"labels": self.kmeans_.predict(z)})


def rows_as_void(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a.reshape(len(a), -1))
    return a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).ravel()


@dataclass
class PatchStates:
    """Exact identity of sensory readings: each distinct reading is a state.

    ``salient`` keeps only the readings whose contrast (max - min) is in the top fraction, as in
    the paper (a memory saving; any criterion would do); the others map to -1.
    """

    salient: float = 1.0

    def fit(self, sensor: np.ndarray) -> "PatchStates":
        keys = rows_as_void(sensor)
        vocab, inverse = np.unique(keys, return_inverse=True)
        if self.salient < 1.0:
            rows = np.zeros(len(vocab), dtype=np.int64)
            rows[inverse] = np.arange(len(inverse))
            flat = sensor.reshape(len(sensor), -1)[rows]
            contrast = flat.max(axis=1) - flat.min(axis=1)
            keep = contrast >= np.quantile(contrast, 1.0 - self.salient)
            new_id = np.where(keep, np.cumsum(keep) - 1, -1)
            vocab = vocab[keep]
            self.states_ = new_id[inverse].astype(np.int64)
        else:
            self.states_ = inverse.astype(np.int64).ravel()
        self.vocabulary_ = vocab
        self.dtype_ = sensor.dtype
        return self

    @property
    def n_states(self) -> int:
        return len(self.vocabulary_)

    def transform(self, sensor: np.ndarray) -> np.ndarray:
        """State of each reading, -1 for a reading never seen in fit."""
        keys = rows_as_void(np.asarray(sensor, dtype=self.dtype_))
        pos = np.clip(np.searchsorted(self.vocabulary_, keys), 0, max(self.n_states - 1, 0))
        if self.n_states == 0:
            return np.full(len(keys), -1, np.int64)
        return np.where(self.vocabulary_[pos] == keys, pos, -1).astype(np.int64)


def field_contents(obs) -> np.ndarray:
    """(n, n_fields, field_pixels) receptive-field contents (retina ``description["fields"]``)."""
    fields = np.asarray(obs.description["fields"])
    return obs.sensor[:, fields]


def field_codebook(obs, n_codes: int = DEFAULT_N_CODES, seed: int = 0, *,
                   save: bool = False) -> np.ndarray:
    """A k-means codebook of field contents shared by all fields (the paper's retina step).

    Read from the evaluator's precomputed store when it holds this very computation
    (:mod:`smcbench.precomputed`); ``save`` writes it there (the evaluator's data preparation).
    """
    from . import precomputed
    x = field_contents(obs).reshape(-1, np.asarray(obs.description["fields"]).shape[1])
    x = x.astype(np.float64)
    address = precomputed.key("field-codebook", {"n_codes": n_codes, "seed": seed, "n_init": 4}, x)
    hit = precomputed.load(address, ("centres",))
    if hit is not None and hit["centres"].shape == (n_codes, x.shape[1]):
        return hit["centres"]
    from sklearn.cluster import KMeans
    centres = KMeans(n_codes, n_init=4, random_state=seed).fit(x).cluster_centers_
    if save:
        precomputed.save(address, {"centres": centres})
    return centres


def precompute_states(obs, seed: int, threads: int = 1, others: tuple = ()) -> list[str]:
    """The evaluator's data preparation: store the paper's discretisation of ``obs`` (train)
    for ``seed`` (k-means states of a continuous body, the field codebook of a retina), computed
    with ``threads`` BLAS/OpenMP threads as a method's run has them, and the states' assignment
    of ``obs`` and of the ``others`` observations (the test split); returns what was stored.

    Every baseline and track of the instance then reads it instead of computing it again; a
    result is a pure function of its key (:mod:`smcbench.precomputed`), so scores do not move.
    """
    from threadpoolctl import threadpool_limits

    from . import precomputed
    if precomputed.store_dir() is None:
        return []
    form = sensorimotor_form(obs.description)
    with threadpool_limits(threads):
        if form == "continuous":
            features = sensorimotor_features(obs)
            model = KMeansStates(DEFAULT_N_STATES, seed=seed).fit(features)
            if not model.cached_:
                model.save()
                # read back, as a method's run reads it: its transform is the stored centres'
                model = KMeansStates(DEFAULT_N_STATES, seed=seed).fit(features)
            for split in (obs, *others):
                model.save_transform(sensorimotor_features(split))
            return ["kmeans-states", "kmeans-transform"]
        if form == "fields":
            field_codebook(obs, DEFAULT_N_CODES, seed, save=True)
            return ["field-codebook"]
    return []


def encode_fields(obs, codebook: np.ndarray) -> np.ndarray:
    """(n, n_fields) nearest code of each field's content."""
    f = field_contents(obs).astype(np.float64)
    d = (f ** 2).sum(-1)[..., None] - 2 * f @ codebook.T + (codebook ** 2).sum(1)
    return d.argmin(axis=-1).astype(np.int64)


# -- at scale ---------------------------------------------------------------------------------
def check_features(features, name: str = "features", n_cols: int | None = None) -> np.ndarray:
    """A finite 2-D float array, or a one-line ValueError naming ``name``."""
    x = np.asarray(features)
    if x.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array (rows x features), got shape {x.shape}")
    if not np.issubdtype(x.dtype, np.number) or np.issubdtype(x.dtype, np.complexfloating):
        raise ValueError(f"{name} must hold real numbers, got dtype {x.dtype}")
    if n_cols is not None and x.shape[1] != n_cols:
        raise ValueError(f"{name} has {x.shape[1]} columns, the fitted discretiser expects {n_cols}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return x


@dataclass
class MiniBatchStates:
    """k-means discretisation of standardised features that scales to 1e7 steps x 50,000 states.

    Same API as :class:`KMeansStates` (``fit(features) -> self``, ``states_``, ``transform``,
    ``n_states``, ``seed``), for when sklearn cannot keep up: at 1e6 steps x 5,000 states
    ``sklearn.cluster.MiniBatchKMeans`` already takes ~40 s to fit and ~4.5 s to predict,
    because every assignment compares a point with all K centres (O(n K) per pass).  Here:

    1. standardise each column (mean 0, sd 1, as KMeansStates);
    2. draw a seeded random subsample of ``max(sample_per_state * K, min_sample)`` rows (all
       rows if fewer) and start from K of its distinct rows: chosen by k-means++ among 3K of
       them (sklearn's ``kmeans_plusplus``, one BLAS thread) when ``init="k-means++"``, or
       ``"auto"`` and K <= ``kmeanspp_max`` (its cost grows as K^2: ~2 s at K = 5,000, ~40 s
       at 20,000), else at random (``"random"``).  Random starts cost quality: on wall-like
       data at 1e6 steps the final inertia was 25% (K = 500) and 46% (K = 5,000) higher than
       from k-means++; sklearn's MiniBatchKMeans ended 9% and 141% above k-means++
       (benchmarks/README.md);
    3. run Lloyd iterations on the subsample: nearest centre by a KD-tree over the centres
       (``scipy.spatial.cKDTree``, O(log K) per point, ``workers`` threads), centre update by
       ``np.bincount`` sums; an emptied centre moves to the subsample point farthest from its
       centre.  Stop after ``max_iter`` iterations or when at most a fraction ``tol`` of the
       subsample changes centre;
    4. assign every row to its nearest final centre, in chunks of ``chunk_size`` rows (bounded
       memory).

    Deterministic for a seed whatever ``workers`` is: the KD-tree answers each query point on
    its own (threads only split the points), the bincount sums run in one fixed order, and the
    only BLAS call (k-means++) runs on one thread.  ``inertia_`` is the sum of squared standardised distances of the fitted
    rows to their centres (comparable with KMeansStates' ``kmeans_.inertia_``).

    Limit: a KD-tree is fast in low dimension (the wall world's ``sensorimotor_features`` has
    2 columns); its cost grows quickly with the number of columns and beyond ~10 it is usually
    no better than brute force (not measured here): use :class:`KMeansStates` or sklearn's MiniBatchKMeans there.
    """

    n_states: int = 430
    seed: int = 0
    max_iter: int = 30
    tol: float = 1e-3
    sample_per_state: int = 40
    min_sample: int = 100_000
    chunk_size: int = 1 << 20
    workers: int = 1
    init: str = "auto"
    kmeanspp_max: int = 5000

    def _check_params(self, n_rows: int) -> None:
        ints = {"n_states": 1, "max_iter": 0, "sample_per_state": 1, "min_sample": 1,
                "chunk_size": 1, "seed": 0, "kmeanspp_max": 0}
        for key, low in ints.items():
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ValueError(f"{key} must be an integer >= {low}, got {v!r}")
        w = self.workers
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not (w >= 1 or w == -1):
            raise ValueError(f"workers must be a positive integer or -1 (all cores), got {w!r}")
        if self.init not in ("auto", "k-means++", "random"):
            raise ValueError(f"init must be 'auto', 'k-means++' or 'random', got {self.init!r}")
        if not 0 <= self.tol < 1:
            raise ValueError(f"tol must be in [0, 1), got {self.tol!r}")
        if self.n_states > n_rows:
            raise ValueError(f"n_states={self.n_states} is larger than the number of rows of "
                             f"features ({n_rows})")

    def _standardise(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.mean_) / self.scale_

    def fit(self, features: np.ndarray) -> "MiniBatchStates":
        from scipy.spatial import cKDTree
        x = check_features(features)
        self._check_params(len(x))
        rng = np.random.default_rng(self.seed)
        self.mean_ = x.mean(axis=0, dtype=np.float64)
        self.scale_ = x.std(axis=0, dtype=np.float64)
        self.scale_[self.scale_ == 0] = 1.0
        n, k = len(x), int(self.n_states)
        m = min(n, max(self.sample_per_state * k, self.min_sample))
        rows = np.sort(rng.choice(n, m, replace=False)) if m < n else np.arange(n)
        z = self._standardise(x[rows])
        # initial centres: k distinct rows of the subsample, in a seeded random order
        # initial centres from a pool of distinct rows of the subsample, in seeded random order
        order = rng.permutation(m)
        for cand in (order[:min(m, 3 * k)], order):      # usually the first 3k rows suffice
            _, first = np.unique(z[cand], axis=0, return_index=True)
            if len(first) >= k:
                break
        if len(first) < k:
            raise ValueError(f"n_states={k} is larger than the number of distinct rows of "
                             f"features in the fitting sample ({len(first)})")
        pool = z[cand[np.sort(first)[:3 * k]]]
        if self.init == "k-means++" or (self.init == "auto" and k <= self.kmeanspp_max):
            from sklearn.cluster import kmeans_plusplus
            from threadpoolctl import threadpool_limits
            with threadpool_limits(1):                   # BLAS distances: one thread, one answer
                centres, _ = kmeans_plusplus(pool, k, random_state=int(rng.integers(2**31)))
        else:
            centres = pool[:k].copy()
        labels = np.full(m, -1, dtype=np.int64)
        self.n_iter_ = 0
        for it in range(self.max_iter):
            dist, new = cKDTree(centres).query(z, k=1, workers=self.workers)
            changed = np.count_nonzero(new != labels)
            labels = new.astype(np.int64, copy=False)
            count = np.bincount(labels, minlength=k)
            sums = np.column_stack([np.bincount(labels, weights=z[:, j], minlength=k)
                                    for j in range(z.shape[1])])          # a loop over columns
            full = count > 0
            centres[full] = sums[full] / count[full, None]
            empty = np.flatnonzero(~full)
            if empty.size:                                 # relocate to the worst-fitted points
                far = np.argsort(-dist, kind="stable")[:empty.size]
                centres[empty] = z[far]
            self.n_iter_ = it + 1
            if changed <= self.tol * m and not empty.size:
                break
        self.cluster_centers_ = centres
        self.tree_ = cKDTree(centres)
        self.states_, self.inertia_ = self._assign(x)
        return self

    def _assign(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        out = np.empty(len(x), dtype=np.int64)
        inertia = 0.0
        for start in range(0, len(x), self.chunk_size):   # a loop over chunks, not steps
            stop = start + self.chunk_size
            z = self._standardise(x[start:stop])
            dist, idx = self.tree_.query(z, k=1, workers=self.workers)
            out[start:stop] = idx
            inertia += float(np.dot(dist, dist))
        return out, inertia

    def transform(self, features: np.ndarray) -> np.ndarray:
        """Nearest fitted centre of each row (any rows, seen in fit or not), as int64."""
        if not hasattr(self, "tree_"):
            raise ValueError("MiniBatchStates is not fitted: call fit(features) first")
        x = check_features(features, n_cols=len(self.mean_))
        return self._assign(x)[0]
