"""The scalable discretiser (MiniBatchStates) on small known inputs."""
from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from smcbench.states import KMeansStates, MiniBatchStates


def blobs(n_per: int, centres: np.ndarray, sd: float, seed: int):
    rng = np.random.default_rng(seed)
    truth = np.repeat(np.arange(len(centres)), n_per)
    return centres[truth] + rng.normal(0, sd, (len(truth), centres.shape[1])), truth


def wall_like(n: int, seed: int) -> np.ndarray:
    """(sensor, motor) rows of a few walls, with the repeated rows a babbling agent makes."""
    rng = np.random.default_rng(seed)
    theta = np.round(rng.uniform(-0.7, 0.7, n), 3)
    wall = rng.integers(1, 4, n)
    return np.column_stack([np.minimum(wall / np.cos(theta), 3.8), theta])


def test_recovers_well_separated_blobs_and_labels_unseen_rows():
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0], [5.0, 20.0]])
    x, truth = blobs(400, centres, 0.5, seed=1)
    for init in ("k-means++", "random"):
        ms = MiniBatchStates(n_states=5, seed=0, init=init, min_sample=500).fit(x)
        assert ms.states_.dtype == np.int64 and ms.states_.shape == (len(x),)
        if init == "k-means++":
            assert adjusted_rand_score(truth, ms.states_) > 0.99
    ms = MiniBatchStates(n_states=5, seed=0).fit(x)
    new, new_truth = blobs(50, centres, 0.5, seed=2)             # rows never seen in fit
    pred = ms.transform(new)
    assert pred.dtype == np.int64
    assert adjusted_rand_score(new_truth, pred) > 0.99
    np.testing.assert_array_equal(ms.transform(x[:100]), ms.states_[:100])


def test_many_states_follow_the_data_nearly_as_well_as_kmeans():
    x = wall_like(20_000, seed=3)
    km = KMeansStates(n_states=200, seed=0).fit(x)
    # measured: k-means++ 1.06x, random 1.21x sklearn KMeans' inertia on these thin manifolds
    for init, ratio in (("k-means++", 1.1), ("random", 1.3)):
        ms = MiniBatchStates(n_states=200, seed=0, init=init).fit(x)
        assert len(np.unique(ms.states_)) == 200                 # no state left empty
        assert ms.inertia_ < ratio * km.kmeans_.inertia_


@pytest.mark.parametrize("init", ["k-means++", "random"])
def test_deterministic_for_a_seed_whatever_the_threads(init):
    x = wall_like(30_000, seed=4)
    kw = dict(n_states=300, init=init, min_sample=5_000, chunk_size=7_000)
    a = MiniBatchStates(seed=5, workers=1, **kw).fit(x)
    b = MiniBatchStates(seed=5, workers=2, **kw).fit(x)
    c = MiniBatchStates(seed=5, workers=1, **kw).fit(x)
    np.testing.assert_array_equal(a.states_, b.states_)
    np.testing.assert_array_equal(a.states_, c.states_)
    np.testing.assert_array_equal(a.cluster_centers_, b.cluster_centers_)
    d = MiniBatchStates(seed=6, workers=1, **kw).fit(x)
    assert not np.array_equal(a.cluster_centers_, d.cluster_centers_)


def test_chunked_assignment_matches_one_chunk():
    x = wall_like(10_000, seed=7)
    a = MiniBatchStates(n_states=50, chunk_size=999).fit(x)
    b = MiniBatchStates(n_states=50, chunk_size=1 << 20).fit(x)
    np.testing.assert_array_equal(a.states_, b.states_)
    assert a.inertia_ == pytest.approx(b.inertia_, rel=1e-12)


@pytest.mark.parametrize("bad, match", [
    (np.arange(10.0), "features must be a 2-D array"),
    (np.array([[0.0, 1.0], [np.nan, 2.0], [3.0, 4.0]]), "features contains NaN"),
    (np.array([[0.0, 1.0], [np.inf, 2.0], [3.0, 4.0]]), "features contains NaN or infinite"),
    (np.array([["a", "b"], ["c", "d"]]), "features must hold real numbers"),
])
def test_fit_rejects_bad_features_by_name(bad, match):
    with pytest.raises(ValueError, match=match):
        MiniBatchStates(n_states=2).fit(bad)


def test_rejects_too_many_states_and_bad_parameters():
    x = np.random.default_rng(0).random((10, 2))
    with pytest.raises(ValueError, match=r"n_states=11 is larger than the number of rows of features \(10\)"):
        MiniBatchStates(n_states=11).fit(x)
    with pytest.raises(ValueError, match="distinct rows"):
        MiniBatchStates(n_states=3).fit(np.zeros((10, 2)))
    for kw, name in [({"n_states": 0}, "n_states"), ({"workers": 0}, "workers"),
                     ({"init": "kmeans"}, "init"), ({"tol": 1.5}, "tol"),
                     ({"chunk_size": 0}, "chunk_size")]:
        with pytest.raises(ValueError, match=name):
            MiniBatchStates(**{"n_states": 2, **kw}).fit(x)


def test_transform_checks_fit_and_columns():
    x = np.random.default_rng(0).random((100, 2))
    with pytest.raises(ValueError, match="not fitted"):
        MiniBatchStates(n_states=3).transform(x)
    ms = MiniBatchStates(n_states=3).fit(x)
    with pytest.raises(ValueError, match="features has 3 columns, the fitted discretiser expects 2"):
        ms.transform(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="features contains NaN"):
        ms.transform(np.array([[np.nan, 0.0]]))
    assert ms.transform(np.zeros((0, 2))).shape == (0,)
