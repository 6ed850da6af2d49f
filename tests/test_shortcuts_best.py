"""The static candidates, their envelope ``@shortcut-static-best`` and certification against
the best of them (shrunk instances and synthetic records)."""
from __future__ import annotations

import importlib
from functools import lru_cache

import numpy as np
import pytest
import scipy.sparse as sp

from smcbench import metrics
from smcbench.certification import UNCERTIFIED, certify, shortcut_value
from smcbench.dataset import in_memory
from smcbench.evaluation.instance import Instance
from smcbench.evaluation.references import REFERENCES, STATIC_BEST, reference_outputs
from smcbench.records import Record
from smcbench.shortcuts import Given
from smcbench.shortcuts.candidates import CANDIDATES
from smcbench.shortcuts.graphs import graph_partition
from smcbench.spec import resolve
from smcbench.worlds import WORLDS

static_mod = importlib.import_module("smcbench.shortcuts.static")
SHRUNK = {"wall": {**WORLDS["wall"].quick_overrides, "train_steps": 12000, "test_steps": 4000},
          "objects": dict(WORLDS["objects"].quick_overrides),
          "retina": dict(WORLDS["retina"].quick_overrides)}


@lru_cache(maxsize=None)
def _inst(name: str, seed: int = 0) -> Instance:
    return Instance(in_memory(resolve(name, SHRUNK[name]), seed))


def _given(inst: Instance, seed: int) -> Given:
    return Given(inst.train, inst.test, inst.queries, inst.train.description,
                 inst.world.n_contingencies, seed)


def test_the_envelope_is_a_reference_row():
    assert STATIC_BEST in REFERENCES and STATIC_BEST.startswith("@shortcut-")


@pytest.mark.parametrize("world", ["wall", "objects", "retina"])
def test_each_candidate_is_deterministic_and_labels_every_step(world):
    inst = _inst(world)
    a = static_mod.candidate_labels(_given(inst, 2))
    b = static_mod.candidate_labels(_given(inst, 2))
    assert set(a) == set(b) and len(a) >= 5
    for name in a:
        for split, n in (("labels_train", len(inst.train)), ("labels_test", len(inst.test))):
            np.testing.assert_array_equal(a[name][split], b[name][split], err_msg=name)
            assert a[name][split].shape == (n,) and a[name][split].dtype == np.int64
    other = static_mod.candidate_labels(_given(inst, 3))         # the seed is used
    assert any(not np.array_equal(a[n]["labels_test"], other[n]["labels_test"]) for n in a)


def test_candidates_apply_by_the_readings_form_never_the_worlds_name():
    wall, objects = _given(_inst("wall"), 0), _given(_inst("objects"), 0)
    on_wall = {n for n, c in CANDIDATES.items() if c.applies(wall, False)}
    on_objects = {n for n, c in CANDIDATES.items() if c.applies(objects, True)}
    assert {"wall-invariant", "tangent"} <= on_wall and "shared-values" not in on_wall
    assert {"shared-values", "frequency", "recurring"} <= on_objects
    assert "wall-invariant" not in on_objects


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_envelope_is_never_below_the_stable_choice(seed):
    inst = _inst("wall", seed)
    mask, truth = inst.scored.mask, inst.scored.labels
    chosen = reference_outputs("@shortcut-static", inst, seed)
    best = reference_outputs(STATIC_BEST, inst, seed)
    a_chosen = metrics.ari(truth, chosen["labels_test"][mask])
    a_best = metrics.ari(truth, best["labels_test"][mask])
    assert a_best >= a_chosen - 1e-12
    # the summary names the winner, and its value is the row's own
    s = best["summary"]
    assert s["candidate"] in CANDIDATES and s["ari." + s["candidate"]] == pytest.approx(a_best, abs=1e-6)
    assert max(v for k, v in s.items() if k.startswith("ari.")) == pytest.approx(a_best, abs=1e-6)
    assert "bits_gained.best" in s


def test_graph_partition_reads_components_and_recovers_a_planted_partition():
    rng = np.random.default_rng(0)
    # four disjoint cliques of 50: the components, whatever the eigensolver would make of it
    blocks = sp.block_diag([np.ones((50, 50))] * 4, format="csr")
    lab = graph_partition(blocks, 4, 0)
    assert metrics.ari(np.repeat(np.arange(4), 50), lab) == pytest.approx(1.0)
    # a connected planted partition: the capped LOBPCG path
    truth = np.repeat(np.arange(3), 200)
    p = np.where(truth[:, None] == truth[None, :], 0.2, 0.01)
    w = np.triu(rng.random(p.shape) < p, 1)
    w = sp.csr_matrix((w | w.T).astype(float))
    got = graph_partition(w, 3, 0)
    assert metrics.ari(truth, got) > 0.95
    np.testing.assert_array_equal(got, graph_partition(w, 3, 0))


def test_stability_discounts_a_partition_into_nearly_one_group():
    assert static_mod.effective_groups(np.zeros(100, int)) == pytest.approx(1.0)
    assert static_mod.effective_groups(np.arange(100) % 4) == pytest.approx(4.0)
    assert static_mod.effective_groups(np.r_[np.zeros(99), 1]) < 1.1


# -- certification against the best candidate ----------------------------------------------------
def _rec(method: str, seed: int, head: float, bits: float, summary: dict | None = None) -> Record:
    raw = {
        "schema": 1, "method": {"name": method, "label": method, "params": {},
                                "reference": method.startswith("@"),
                                "code_sha256": "0" * 64, "code": "x.py"},
        "dataset": {"name": "d", "version": "1", "instance": "d", "seed": seed,
                    "content_sha256": "0" * 64, "overrides": {}, "private_seed": None},
        "track": "known-k", "seed": seed, "n_contingencies": 3, "versions": {"smcbench": "0"},
        "command": "", "date": "2025-01-01", "status": "ok", "error": None,
        "metrics": {"ari": head, "ami": head, "nll_nats": 1.0, "bits_gained": bits},
        "timing": {}}
    if summary is not None:
        raw["summary"] = summary
    return Record.from_dict(raw)


def test_certification_fails_where_only_a_candidate_the_stability_did_not_pick_comes_close():
    recs = []
    for seed in range(3):
        recs += [_rec("spectral", seed, 0.9, 2.0),
                 _rec("@shortcut-static", seed, 0.3, 0.2, {"candidate": "kmeans"}),
                 _rec(STATIC_BEST, seed, 0.8 if seed == 2 else 0.4, 0.3,
                      {"candidate": "wall-invariant"})]
    c = certify("d", "standard", "ari", "known-k", recs)
    assert c.status == UNCERTIFIED and c.beaten_by == [STATIC_BEST]
    assert [s.passed for s in c.seeds] == [True, True, False]
    assert c.seeds[2].shortcut.label == STATIC_BEST
    # without the envelope row the same records pass: the stable choice alone is far below
    alone = [r for r in recs if r.method.name != STATIC_BEST]
    assert certify("d", "standard", "ari", "known-k", alone).status == "certified"


def test_certification_counts_the_envelopes_best_bits():
    env = _rec(STATIC_BEST, 0, 0.1, 0.2, {"bits_gained.best": 1.8,
                                           "bits_gained.best_candidate": "radius"})
    assert shortcut_value(env, "bits_gained") == pytest.approx(1.8)
    assert shortcut_value(env, "ari") == pytest.approx(0.1)
    c = certify("d", "standard", "ari", "known-k", [_rec("spectral", 0, 0.9, 2.0), env])
    assert c.status == UNCERTIFIED and c.seeds[0].shortcut_bits.value == pytest.approx(1.8)
    far = _rec(STATIC_BEST, 0, 0.1, 0.2, {"bits_gained.best": 1.0})
    assert certify("d", "standard", "ari", "known-k",
                   [_rec("spectral", 0, 0.9, 2.0), far]).status == "certified"
