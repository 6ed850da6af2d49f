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


def _dense_balanced_accuracy(truth, labels):
    """The definition, written the slow way: the whole recall table, then Hungarian."""
    from scipy.optimize import linear_sum_assignment
    cls, t = np.unique(truth, return_inverse=True)
    _, lab = np.unique(labels, return_inverse=True)
    table = np.zeros((len(cls), lab.max() + 1))
    np.add.at(table, (t, lab), 1.0)
    recall = table / table.sum(axis=1, keepdims=True)
    r, c = linear_sum_assignment(recall, maximize=True)
    return (recall[r, c].sum() / len(cls) - 1 / len(cls)) / (1 - 1 / len(cls))


def test_balanced_accuracy_of_truth_is_one_of_one_label_zero_and_of_random_labels_near_zero():
    rng = np.random.default_rng(0)
    truth = rng.choice(4, 40_000, p=[0.76, 0.08, 0.08, 0.08])
    assert metrics.balanced_accuracy(truth, truth) == 1.0
    assert metrics.balanced_accuracy(truth, (truth + 7) * 3) == 1.0     # names do not matter
    assert metrics.balanced_accuracy(truth, np.zeros_like(truth)) == 0.0
    assert abs(metrics.balanced_accuracy(truth, rng.integers(0, 4, truth.size))) < 0.02
    # one label per step recovers nothing of any class: below chance
    assert metrics.balanced_accuracy(truth, np.arange(truth.size)) < -0.3
    # merging one object into the background loses that object's recall only
    merged = np.where(truth == 1, 0, truth)
    assert metrics.balanced_accuracy(truth, merged) == pytest.approx(2 / 3)
    assert metrics.balanced_accuracy(np.zeros(5, np.int64), np.arange(5)) is None
    with pytest.raises(ValueError, match=r"truth and labels differ in length \(3 != 2\)"):
        metrics.balanced_accuracy(np.arange(3), np.arange(2))


def test_balanced_accuracy_matches_the_full_hungarian_matching():
    """The assignment runs on each class's best labels only; that must not change the optimum."""
    rng = np.random.default_rng(1)
    for _ in range(300):
        n_cls, n_lab, n = rng.integers(2, 7), rng.integers(1, 15), rng.integers(5, 80)
        truth, labels = rng.integers(0, n_cls, n), rng.integers(0, n_lab, n) * 5 - 3
        if np.unique(truth).size < 2:
            continue
        assert metrics.balanced_accuracy(truth, labels) == pytest.approx(
            _dense_balanced_accuracy(truth, labels), abs=1e-12)


def test_balanced_recovery_puts_a_background_versus_objects_labelling_far_below_the_truth():
    """76 % background: telling background from "an object" scores ARI 0.9 over all steps but
    1/6 here, since it cannot tell the three objects apart."""
    rng = np.random.default_rng(2)
    truth = rng.choice(4, 40_000, p=[0.76, 0.08, 0.08, 0.08])
    two_groups = (truth > 0).astype(np.int64)
    assert metrics.ari(truth, two_groups) > 0.8                      # the old headline's flaw
    two = metrics.balanced_recovery(truth, two_groups, background=0)
    assert two == pytest.approx({"ari_objects": 0.0, "balanced_accuracy": 1 / 3,
                                 "balanced_recovery": 1 / 6}, abs=1e-12)
    assert metrics.balanced_recovery(truth, truth + 10, background=0) == {
        "ari_objects": 1.0, "balanced_accuracy": 1.0, "balanced_recovery": 1.0}
    rand = metrics.balanced_recovery(truth, rng.integers(0, 4, truth.size), background=0)
    assert abs(rand["balanced_recovery"]) < 0.02
    # objects told apart but the background split in two halves: still well above two groups
    split_bg = np.where((truth == 0) & (rng.random(truth.size) < 0.5), 9, truth)
    assert metrics.balanced_recovery(truth, split_bg, 0)["balanced_recovery"] > 0.8
    # one object only: no ARI among objects, the balanced accuracy alone
    one = metrics.balanced_recovery(np.array([0, 0, 1, 1]), np.array([0, 1, 1, 1]), 0)
    assert one["ari_objects"] is None and one["balanced_recovery"] == one["balanced_accuracy"]


def test_objects_headline_is_the_balanced_recovery_of_the_scored_patches():
    spec = resolve("objects", {"grid": 40, "object_size": 12, "train_scenes": 20,
                               "test_scenes": 6, "n_queries": 300})
    ds = in_memory(spec, 0)
    tr, te = ds.truth("train").steps["patch"], ds.truth("test").steps["patch"]
    inst = Instance(ds)
    truth = score(inst, {"labels_train": np.maximum(tr, 0), "labels_test": np.maximum(te, 0)}, 0.5)
    two = score(inst, {"labels_train": (tr > 0).astype(np.int64),
                       "labels_test": (te > 0).astype(np.int64)}, 0.5)
    assert ds.world.headline == "balanced_recovery"
    assert truth["balanced_recovery"] == 1.0 and truth["ari"] == 1.0
    assert two["balanced_recovery"] == pytest.approx(1 / 6) and two["ari_objects"] == 0.0
    assert two["ari"] > 0.5                                 # what ARI over all steps said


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
