"""The challenge datasets' mechanics: a naive agent's pixel order, and a number of walls per seed."""
from __future__ import annotations

import numpy as np
import pytest

from smcbench.dataset import load
from smcbench.evaluate import run_one
from smcbench.methods import MethodSpec
from smcbench.spec import SpecError, resolve
from smcbench.worlds.retina import Retina

SMALL_RETINA = {"train_scenes": 12, "test_scenes": 5, "saccades_per_scene": 30, "n_queries": 300}


def _roll(world: Retina, seed: int = 4):
    world_ss, split_ss = np.random.SeedSequence(seed).spawn(2)
    setup = world.setup(np.random.default_rng(world_ss))
    return setup, world.rollout(setup, "train", np.random.default_rng(split_ss))


def test_naive_retina_reads_the_same_light_in_its_own_pixel_order():
    plain, naive = Retina(**SMALL_RETINA), Retina(**SMALL_RETINA, permute_fields=True)
    _, a = _roll(plain)
    setup, b = _roll(naive)
    perm = setup["field_permutation"]
    assert perm.shape == (4, 25)
    assert all(sorted(p) == list(range(25)) for p in perm)
    assert len({tuple(p) for p in perm}) == 4                  # one order per field
    np.testing.assert_array_equal(b.obs["sensor"], naive.permute(a.obs["sensor"], perm))
    np.testing.assert_array_equal(naive.unpermute(b.obs["sensor"], perm), a.obs["sensor"])
    pix = naive.field_pixels()
    for f in range(4):   # sensor j of field f reads pixel perm[f, j] of that field
        np.testing.assert_array_equal(b.obs["sensor"][:, pix[f]], a.obs["sensor"][:, pix[f][perm[f]]])
    assert not np.array_equal(a.obs["sensor"], b.obs["sensor"])


@pytest.mark.parametrize("naive_name, plain_name, extra, hidden, shape, headline", [
    ("retina-naive", "retina", {}, "pixel_source", (100,), "pixel_map_score"),
    ("retina-paper", "retina-paper", {"permute_fields": True}, "field_permutation", (4, 25),
     "visual_field_accuracy")])
def test_naive_retina_hides_its_permutation_and_scores_in_camera_order(
        tmp_path, naive_name, plain_name, extra, hidden, shape, headline):
    ds = load(naive_name, 0, overrides=dict(SMALL_RETINA, **extra), root=tmp_path)
    assert hidden not in str(ds.world.description())
    assert ds.truth("train").setup[hidden].shape == shape
    plain = load(plain_name, 0, overrides=SMALL_RETINA, root=tmp_path)
    # same scenes, same saccades: the outcomes do not depend on the agent's pixel order
    np.testing.assert_array_equal(ds.answers(), plain.answers())
    np.testing.assert_array_equal(ds.queries().alphabet["codebook"], plain.queries().alphabet["codebook"])
    truth = run_one(MethodSpec("@truth"), ds, "known-k", 0)
    ref = run_one(MethodSpec("@truth"), plain, "known-k", 0)
    assert truth["metrics"][headline] == 1.0
    assert truth["metrics"]["bits_gained"] == pytest.approx(ref["metrics"]["bits_gained"])
    assert truth["metrics"]["bits_gained"] > 0.3


def test_unknown_k_walls_change_with_the_seed_and_stay_hidden(tmp_path):
    spec = resolve("wall-unknown-k")
    counts = [spec.make_world(s).n_walls for s in range(8)]
    assert len(set(counts)) > 2 and all(5 <= c <= 20 for c in counts)
    assert counts == [spec.make_world(s).n_walls for s in range(8)]       # deterministic
    small = {"train_steps": 4000, "test_steps": 2000, "episode_steps": 1000, "n_queries": 100}
    ds = load("wall-unknown-k", 3, overrides=small, root=tmp_path)
    assert ds.world.n_contingencies == counts[3]
    assert int(ds.truth("train").steps["wall"].max()) < counts[3]
    assert "n_walls" not in str(ds.world.description())
    fixed = resolve("wall-unknown-k", {"n_walls": 7})                    # an override fixes it
    assert fixed.make_world(0).n_walls == fixed.make_world(1).n_walls == 7


def test_bad_per_seed_choices_are_named(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "bad", "version": "1", "world": "wall", "params": {},'
                   ' "per_seed": {"n_walls": [4, 1]}}')
    with pytest.raises(SpecError, match="per_seed 'n_walls'"):
        resolve(bad)
    bad.write_text('{"name": "bad", "version": "1", "world": "wall", "params": {},'
                   ' "per_seed": {"n_walls": []}}')
    with pytest.raises(SpecError, match="per_seed"):
        resolve(bad)
