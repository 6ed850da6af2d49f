"""The three baselines as ordinary submissions: planted partitions and small world instances."""
from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import adjusted_rand_score

from smcbench.evaluate import evaluate
from smcbench.methods import resolve_class
from smcbench.partition import planted_partition

from conftest import ROOT

BASELINES = {name: f"{ROOT / 'baselines' / f}" for name, f in
             [("Spectral", "spectral.py:Spectral"), ("MarkovClustering", "markov.py:MarkovClustering"),
              ("Modularity", "modularity.py:Modularity")]}
WALL = {"n_walls": 5, "p_env": 0.002, "train_steps": 24000, "test_steps": 8000,
        "episode_steps": 4000, "n_queries": 2000}
# p_background 0.3: the first background must fade, as it does over 300 scenes at 0.05; 200 scenes:
# with 100, MCL splits the three lattice objects into 3 groups (ARI 0.64), with 200 it finds 4 (0.99)
OBJECTS = {"grid": 36, "object_size": 9, "min_gap": 2, "train_scenes": 200, "test_scenes": 6,
           "p_background": 0.3,
           "n_queries": 1000}
RETINA = {"train_scenes": 60, "test_scenes": 40, "n_queries": 500}  # MI needs ~4,000 test transitions
LIMITS = {"time_limit_s": 300, "memory_limit_mb": 4096}


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_partition_rule_recovers_a_planted_partition(name):
    cls = resolve_class(BASELINES[name])
    counts, truth = planted_partition(600, 6, 12, 0.02, seed=3)
    T = counts.multiply(1.0 / np.maximum(counts.sum(axis=1), 1)).tocsr()
    from smcbench.graph import symmetrize
    method = cls(seed=0, n_contingencies=6)
    labels = method._partition(symmetrize(T), T)
    assert adjusted_rand_score(truth, labels) > 0.95


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_baselines_on_small_world_instances(name):
    spec = BASELINES[name]
    # the paper's flat wall: recovered; the relief wall (v2): runs unchanged
    for dataset in ("wall-paper", "wall"):
        wall = evaluate(spec, dataset, seeds=[0], tracks=["known-k"], overrides=WALL,
                        limits=LIMITS, command="test")[0]
        assert wall["status"] == "ok", wall["error"]
        assert wall["summary"]["n_states"] == 430
        if dataset == "wall-paper":
            assert wall["metrics"]["ari"] > 0.8, wall["metrics"]
    objects = evaluate(spec, "objects", seeds=[0], tracks=["known-k", "unknown-k"], overrides=OBJECTS,
                       limits=LIMITS, command="test")
    for rec in objects:
        assert rec["status"] == "ok", rec["error"]
    known = objects[0]["metrics"]
    assert known["ari"] > 0.95 and known["bits_gained"] > 0, known
    assert objects[1]["n_contingencies"] is None and objects[1]["summary"]["n_subgraphs"] >= 1


def test_spectral_recovers_the_visual_field_and_the_noise_control():
    """The paper's setting (fields and saccade vectors in the description)."""
    res = {}
    for ds in ("retina-paper", "retina-noise-paper"):
        rec = evaluate(BASELINES["Spectral"], ds, seeds=[0], tracks=["known-k"], overrides=RETINA,
                       limits=LIMITS, command="test")[0]
        assert rec["status"] == "ok", rec["error"]
        res[ds] = rec["metrics"]
    assert res["retina-paper"]["visual_field_accuracy"] == 1.0
    assert res["retina-noise-paper"]["visual_field_accuracy"] == 1.0
    assert res["retina-paper"]["pixel_map_score"] == 1.0     # one field width: fields = pixels
    assert res["retina-paper"]["env_predictability_bits"] > 0.2
    assert res["retina-noise-paper"]["env_predictability_bits"] < 0.05


def test_baselines_are_installed_entry_points():
    from smcbench.methods import entry_points
    eps = entry_points()
    assert {"spectral", "markov", "modularity"} <= set(eps)
    assert resolve_class("spectral").__name__ == "Spectral"
