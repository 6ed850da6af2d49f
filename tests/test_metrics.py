"""Metrics against known cases, and the likelihood ordering that makes the score meaningful."""
from __future__ import annotations

import numpy as np
import pytest

from smcbench import metrics
from smcbench.dataset import in_memory
from smcbench.evaluation.instance import Instance
from smcbench.evaluation.scoring import score
from smcbench.predictor import pooled_distribution, pooled_log_proba
from smcbench.spec import resolve


def test_ari_of_truth_is_one_and_of_random_labels_is_zero():
    rng = np.random.default_rng(0)
    truth = rng.integers(0, 15, 50_000)
    assert metrics.ari(truth, truth) == 1.0
    assert metrics.ari(truth, (truth + 3) % 15) == 1.0        # names do not matter
    assert abs(metrics.ari(truth, rng.integers(0, 15, 50_000))) < 0.005
    assert metrics.ami(truth, truth) == pytest.approx(1.0)
    assert metrics.ami(np.arange(5000), np.arange(5000)) is None   # too fine to compute


def test_pooled_predictor_is_normalised_and_smoothed():
    rng = np.random.default_rng(1)
    g, x, o = rng.integers(0, 4, 500), rng.integers(0, 3, 500), rng.integers(0, 6, 500)
    qg, qx = np.array([0, 1, 7]), np.array([2, 0, 1])           # group 7 never seen
    table = pooled_distribution(g, x, o, qg, qx, 6, alpha=0.5)
    np.testing.assert_allclose(np.exp(table).sum(axis=1), 1.0)
    np.testing.assert_allclose(table[2], np.log(1 / 6))         # unseen group -> uniform
    n = ((g == 0) & (x == 2) & (o == 4)).sum()
    tot = ((g == 0) & (x == 2)).sum()
    assert pooled_log_proba(g, x, o, qg[:1], qx[:1], np.array([4]), 6, 0.5)[0] == \
        pytest.approx(np.log((n + 0.5) / (tot + 3.0)))


def test_mutual_information_correction_removes_small_sample_bias():
    rng = np.random.default_rng(2)
    a, b = rng.integers(0, 10, 1500), rng.integers(0, 10, 1500)
    assert metrics.mutual_information_bits(a, b, 10) < 0.02
    assert metrics.mutual_information_bits(a, a, 10) == pytest.approx(np.log2(10), abs=0.05)


def _partitions(rng, tr, te, k):
    def noisy(lab, frac):
        lab = lab.copy()
        m = rng.random(len(lab)) < frac
        lab[m] = rng.integers(0, k, m.sum())
        return lab
    return {
        "truth": (tr, te),
        "good": (noisy(tr, 0.1), noisy(te, 0.1)),
        "random": (rng.integers(0, k, len(tr)), rng.integers(0, k, len(te))),
        "one group": (np.zeros_like(tr), np.zeros_like(te)),
        "singletons": (np.arange(len(tr)), np.arange(len(te)) + len(tr)),
    }


@pytest.mark.parametrize("name, over, label", [
    ("wall", {"train_steps": 40_000, "test_steps": 20_000, "episode_steps": 10_000,
              "n_queries": 4000}, "wall"),
    ("objects", {"grid": 40, "object_size": 12, "train_scenes": 30, "test_scenes": 8,
                 "n_queries": 3000}, "patch"),
])
def test_likelihood_rewards_the_right_partition(name, over, label):
    spec = resolve(name, over)
    ds = in_memory(spec, 0)
    tr, te = ds.truth("train").steps[label], ds.truth("test").steps[label]
    nll = {}
    inst = Instance(ds)
    for key, (a, b) in _partitions(np.random.default_rng(0), tr, te, spec.make_world().n_contingencies).items():
        nll[key] = score(inst, {"labels_train": a, "labels_test": b}, spec.evaluation["alpha"])["nll_nats"]
    assert nll["truth"] < nll["good"] < nll["random"], nll
    assert nll["one group"] > nll["truth"] and nll["singletons"] > nll["truth"], nll


@pytest.mark.parametrize("suffix", ["", "-paper"])
def test_environment_predictability_vanishes_on_noise(suffix):
    vals = {}
    for name in ("retina", "retina-noise"):
        spec = resolve(name + suffix, {"train_scenes": 60, "test_scenes": 40, "n_queries": 500})
        ds = in_memory(spec, 0)
        w = ds.world
        if w.body_hidden:   # the true map in the agent's own pixel order
            true = {"pixel_map": w.map_to_agent(w.pixel_map(), ds.truth("train").setup["pixel_source"])}
        else:
            true = {"visual_field_map": w.visual_field_map()}
        m = score(Instance(ds), {"labels_train": np.zeros(len(ds.observations("train")), np.int64),
                                 "labels_test": np.zeros(len(ds.observations("test")), np.int64),
                                 **true}, 0.5)
        assert m["pixel_map_score"] == 1.0
        vals[name] = m["env_predictability_bits"]
    assert vals["retina"] > 0.2 and vals["retina-noise"] < 0.05, vals


def test_heldout_alpha_follows_the_data():
    from smcbench.predictor import ALPHA_GRID, heldout_alpha
    rng = np.random.default_rng(3)
    n = 20_000
    g = rng.integers(0, 5, n)
    x = np.zeros(n, np.int64)
    determined = heldout_alpha(g, x, g * 2, 10)             # outcome fixed by the group
    assert determined == ALPHA_GRID[0]
    # each block of the samples sees outcomes the others never do: heavy smoothing wins
    drifting = np.repeat(np.arange(5), n // 5) * 2 + rng.integers(0, 2, n)
    assert heldout_alpha(np.zeros(n, np.int64), x, drifting, 10) >= 10
    assert heldout_alpha(g, x, drifting, 10) == heldout_alpha(g, x, drifting, 10)  # deterministic


def test_heldout_alpha_removes_the_fixed_alpha_artefact_on_little_data():
    """With 10k steps some walls are never seen in training: a fixed alpha of 0.5 made random
    labels gain more than a bit over the marginal (thin counts = flatter predictions); alpha
    chosen per model on held-out train blocks leaves random labels near zero and the truth far
    above them.  Measured on the paper's flat wall with wall-lowdata's sizes (wall-lowdata v1)."""
    from smcbench.evaluation.references import reference_outputs
    lowdata = resolve("wall-lowdata").params
    spec = resolve("wall-paper", {"train_steps": lowdata["train_steps"],
                                  "episode_steps": lowdata["episode_steps"],
                                  "test_steps": 20_000, "n_queries": 4000})
    ds = in_memory(spec, 0)
    fixed, tuned = {}, {}
    for ref in ("@truth", "@chance"):
        out = reference_outputs(ref, Instance(ds), 0)
        fixed[ref] = score(Instance(ds), out, 0.5)["bits_gained"]
        tuned[ref] = score(Instance(ds), out, "heldout")
    assert fixed["@chance"] > 0.8, fixed                      # the artefact, as it was
    assert abs(tuned["@chance"]["bits_gained"]) < 0.3, tuned
    assert tuned["@truth"]["bits_gained"] > tuned["@chance"]["bits_gained"] + 1.0, tuned
    assert tuned["@chance"]["marginal_alpha"] > 1.0           # the marginal wants heavy smoothing
