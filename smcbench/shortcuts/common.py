"""What every shortcut is given, and the small numeric tools the shortcuts share.

A shortcut receives exactly what a submitted method receives (:class:`Given`): the train and
test observations, the queries (steps, targets, outcome alphabet), the body's ``description``,
the known number of contingencies on the known-k track (None on the unknown-k track) and the
evaluation seed.  It never sees truth.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

#: train readings a clustering is fitted on (every other reading takes its nearest one's label)
SUBSAMPLE = 20_000
#: the number of groups a shortcut assumes on the unknown-k track, by the body's form (a method
#: written for this benchmark may assume as much of the paper's worlds); other forms: one group
DEFAULT_K = {"continuous": 15, "patches": 4}


@dataclass(frozen=True)
class Given:
    """A shortcut's inputs: what a method's job holds, nothing else."""

    train: Any
    test: Any
    queries: Any
    description: Mapping[str, Any]
    n_contingencies: int | None
    seed: int

    @property
    def form(self) -> str:
        """The body's form as its description states it (:func:`smcbench.states.sensorimotor_form`):
        what decides which shortcut applies, never the world's name."""
        from ..states import sensorimotor_form
        return sensorimotor_form(dict(self.description))

    @property
    def k(self) -> int:
        """The number of groups: the known-k track's, else the usual count of the body's form."""
        if self.n_contingencies:
            return int(self.n_contingencies)
        return DEFAULT_K.get(self.form, 1)


def rng_for(seed: int, tag: int) -> np.random.Generator:
    """A generator seeded from the evaluation seed and a shortcut's own stream tag."""
    return np.random.default_rng([int(seed), int(tag)])


def unlabelled(given: Given) -> dict[str, np.ndarray]:
    """One label for every step (a shortcut that labels nothing useful)."""
    return {"labels_train": np.zeros(len(given.train), np.int64),
            "labels_test": np.zeros(len(given.test), np.int64)}


def standardise(train: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    """Columns scaled by the train split's mean and standard deviation."""
    mu, sd = train.mean(axis=0), train.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    return [(x - mu) / sd for x in (train, *others)]


def readings(obs: Any) -> np.ndarray:
    """One row per step: (sensor..., motor...) as float64 (a single reading, nothing else)."""
    return np.column_stack([np.asarray(obs.sensor, np.float64),
                            np.asarray(obs.motor, np.float64)])


def subsample(n: int, seed: int, size: int = SUBSAMPLE, tag: int = 0x5C07) -> np.ndarray:
    """Sorted indices of ``size`` of ``n`` rows drawn without replacement (all when fewer)."""
    if n <= size:
        return np.arange(n)
    return np.sort(rng_for(seed, tag).choice(n, size, replace=False))


def nearest_label(ref: np.ndarray, ref_labels: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Label of the nearest reference row (KD-tree): extends a clustering to every reading.

    Each distinct row of ``x`` is looked up once (a discrete sensor repeats its readings, and a
    KD-tree query in many dimensions is the slow part); a repeated row gets its first copy's
    answer, the very one the tree gives it."""
    from scipy.spatial import cKDTree
    x = np.ascontiguousarray(x)
    if x.ndim != 2 or len(x) == 0:
        _, idx = cKDTree(ref).query(x, k=1)
        return np.asarray(ref_labels, np.int64)[idx]
    _, first, inv = np.unique(row_keys(x), return_index=True, return_inverse=True)
    _, idx = cKDTree(ref).query(x[first], k=1)
    return np.asarray(ref_labels, np.int64)[np.asarray(idx)[inv.ravel()]]


def row_keys(rows: np.ndarray) -> np.ndarray:
    """Each row as one opaque hashable value (exact identity of its bytes), for grouping."""
    r = np.ascontiguousarray(rows)
    if r.ndim == 1:
        r = r[:, None]
    return r.view(np.dtype((np.void, r.dtype.itemsize * r.shape[1]))).ravel()
