"""The static candidates fitted once per instance and shared by ``@shortcut-static``,
``@shortcut-sensor`` and ``@shortcut-static-best``: the same outputs as fitting per row, and
one fit per instance, seed and k (shrunk instances)."""
from __future__ import annotations

import importlib
from functools import lru_cache

import numpy as np
import pytest

from smcbench.dataset import in_memory
from smcbench.evaluation.instance import Instance
from smcbench.evaluation.references import STATIC_BEST, candidate_pool, reference_outputs
from smcbench.shortcuts import Given
from smcbench.shortcuts.blind import sensor_only
from smcbench.spec import resolve
from smcbench.worlds import WORLDS

static_mod = importlib.import_module("smcbench.shortcuts.static")
SHRUNK = {"wall": {**WORLDS["wall"].quick_overrides, "train_steps": 12000, "test_steps": 4000},
          "objects": dict(WORLDS["objects"].quick_overrides)}


@lru_cache(maxsize=None)
def _dataset(name: str, seed: int = 0):
    return in_memory(resolve(name, SHRUNK[name]), seed)


def _given(inst: Instance, seed: int, k: int | None) -> Given:
    return Given(inst.train, inst.test, inst.queries, inst.train.description, k, seed)


def _same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key in a:
        if isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:
            assert a[key] == b[key], key


@pytest.mark.parametrize("world", ["wall", "objects"])
def test_a_pool_gives_the_outputs_each_row_fits_alone(world):
    inst = Instance(_dataset(world))
    given = _given(inst, 1, inst.world.n_contingencies)
    pool = static_mod.CandidatePool(given)
    _same(static_mod.static(given, pool=pool), static_mod.static(given))
    _same(sensor_only(given, pool=pool), sensor_only(given))
    alone = static_mod.candidate_labels(given)                 # half A only, as before
    shared = static_mod.candidate_labels(given, pool=pool)
    assert set(alone) == set(shared) and len(alone) >= 5
    for name in alone:
        _same(alone[name], shared[name])


def test_the_rows_of_both_tracks_fit_the_candidates_once(monkeypatch):
    inst = Instance(_dataset("wall"))
    calls = []
    real = static_mod.fit_candidates
    monkeypatch.setattr(static_mod, "fit_candidates",
                        lambda *a, **kw: calls.append(kw.get("stable", True)) or real(*a, **kw))
    for name in ("@shortcut-static", "@shortcut-sensor", STATIC_BEST):
        for track in ("known-k", "unknown-k"):
            reference_outputs(name, inst, 0, track)
    ks = {_given(inst, 0, None).k, _given(inst, 0, inst.world.n_contingencies).k}
    assert calls == [True] * len(ks)                    # one pool per k, both halves fitted
    k = _given(inst, 0, None).k
    assert candidate_pool(inst, _given(inst, 0, None)) is candidate_pool(inst, _given(inst, 0, k))
    assert candidate_pool(inst, _given(inst, 1, None)) is not candidate_pool(
        inst, _given(inst, 0, None))                    # another seed fits again


def test_a_pools_labels_are_copies():
    inst = Instance(_dataset("wall"))
    pool = candidate_pool(inst, _given(inst, 0, inst.world.n_contingencies))
    a = pool.labels("kmeans")
    a["labels_test"][:] = -7                            # a caller's edit stays its own
    assert (pool.labels("kmeans")["labels_test"] >= 0).all()
    with pytest.raises(ValueError, match="does not apply"):
        pool.labels("shared-values")                    # readings do not recur on the wall


def test_nearest_label_answers_each_repeated_reading_as_the_tree_does():
    from scipy.spatial import cKDTree

    from smcbench.shortcuts.common import nearest_label
    rng = np.random.default_rng(1)
    for dims in (1, 3, 11):
        ref = rng.integers(0, 4, (2000, dims)).astype(np.float64)      # many tied distances
        labels = rng.integers(0, 9, len(ref))
        for x in (rng.integers(0, 4, (20000, dims)).astype(np.float64),  # readings repeat
                  rng.standard_normal((5000, dims))):                   # every one distinct
            expected = labels[cKDTree(ref).query(x, k=1)[1]]
            np.testing.assert_array_equal(nearest_label(ref, labels, x), expected)
