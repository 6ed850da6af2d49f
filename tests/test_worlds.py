"""The physics of the three worlds, checked against their definitions."""
from __future__ import annotations

import numpy as np
import pytest

from smcbench.worlds import Objects, Retina, Wall
from smcbench.worlds.base import Rollout
from smcbench.worlds.policies import fold

from conftest import SMALL


def _roll(world, split="train", seed=0):
    rng = np.random.default_rng(seed)
    setup = world.setup(rng)
    return setup, world.rollout(setup, split, rng)


def test_fold_reflects_into_the_interval():
    x = np.linspace(-10, 10, 10001)
    y = fold(x, -1.0, 1.0)
    assert y.min() >= -1 and y.max() <= 1
    inside = np.abs(x) <= 1
    np.testing.assert_allclose(y[inside], x[inside])
    np.testing.assert_allclose(fold(np.array([1.25, -1.5]), -1, 1), [0.75, -0.5])


def test_wall_reading_is_distance_along_the_ray_with_saturation():
    w = Wall.from_params(SMALL["wall"])
    _, r = _roll(w)
    theta, wall = r.obs["motor"][:, 0], r.truth["wall"]
    d = np.linspace(1, 3, 15)[wall]
    np.testing.assert_allclose(r.obs["sensor"][:, 0], np.minimum(d / np.cos(theta), 3.8))
    assert np.abs(theta).max() <= np.pi / 4 + 1e-12
    assert (r.obs["sensor"][:, 0] == 3.8).any(), "saturation must occur with the defaults"


def test_wall_motor_babbling_and_environment_rates():
    w = Wall.from_params({"train_steps": 200_000, "episode_steps": 20_000})
    _, r = _roll(w)
    same_ep = r.obs["t"][1:] > 0
    moved = r.obs["command"][1:, 0][same_ep] != 0
    # reflection can only shorten a step, never cancel it: moves happen with p_motor = 0.5
    assert abs(moved.mean() - 0.5) < 0.01
    jumps = (np.diff(r.truth["wall"]) != 0)[same_ep]
    assert 0.0006 < jumps.mean() < 0.0014          # p_env = 1e-3
    # the command is the displacement that led to the step
    np.testing.assert_allclose(r.obs["command"][1:, 0][same_ep],
                               np.diff(r.obs["motor"][:, 0])[same_ep])
    assert (r.obs["command"][r.obs["t"] == 0] == 0).all()


def test_wall_queries_are_answered_by_the_simulator():
    w = Wall.from_params(SMALL["wall"])
    rng = np.random.default_rng(1)
    setup = w.setup(rng)
    train, test = w.rollout(setup, "train", rng), w.rollout(setup, "test", rng)
    q = w.queries(setup, train, test, rng)
    both = Rollout.concat([test, q.probe])
    reading = w.sense(setup, q.inputs["target"][:, 0], both.truth["wall"][q.inputs["step"]])
    np.testing.assert_array_equal(q.answers["outcome"], w.outcome_bin(reading))
    assert q.answers["outcome"].max() == w.n_outcome_bins - 1   # saturation bin is used


def test_objects_patch_is_the_same_wherever_the_object_is():
    w = Objects.from_params(SMALL["objects"])
    setup, r = _roll(w)
    tex = setup["textures"]
    k, side = w.sensor_size, w.side
    pos_xy = r.obs["motor"].astype(int)
    pure = r.truth["patch"] > 0
    assert pure.sum() > 100
    positions = r.episode_truth["positions"].reshape(-1, w.n_objects, 2)
    for i in np.nonzero(pure)[0][:400]:
        obj = r.truth["patch"][i] - 1
        ox, oy = positions[r.obs["episode"][i], obj]
        x, y = pos_xy[i] - (ox, oy)      # patch corner inside the object's texture
        np.testing.assert_array_equal(r.obs["sensor"][i], tex[obj, y:y + k, x:x + k].ravel())
    # every lattice position of a train scene is visited exactly once
    assert (pos_xy % w.stride == 0).all()
    idx = (pos_xy[:, 1] // w.stride) * side + pos_xy[:, 0] // w.stride
    for ep in np.unique(r.obs["episode"]):
        assert np.array_equal(np.sort(idx[r.obs["episode"] == ep]), np.arange(side * side))


def test_objects_first_scene_has_no_overlap_and_later_backgrounds_are_redrawn():
    w = Objects.from_params(dict(SMALL["objects"], train_scenes=200, p_background=0.05))
    rng = np.random.default_rng(3)
    setup = w.setup(rng)
    scenes = w.scenes(setup, 200, rng)
    p = scenes["positions"][0]
    gap = np.abs(p[:, None] - p[None]).max(axis=2) + np.eye(len(p), dtype=int) * 999
    assert (gap >= w.object_size + w.min_gap).all()
    bg = scenes["background"]
    assert bg[0] == 0 and (np.diff(bg) >= 0).all() and 2 <= bg[-1] <= 25   # ~10 redraws
    np.testing.assert_array_equal(scenes["values"][0][scenes["owner"][0] == 0],
                                  setup["background"][scenes["owner"][0] == 0])


def test_objects_queries_point_at_elements_the_probe_scene_never_showed():
    w = Objects.from_params(SMALL["objects"])
    rng = np.random.default_rng(5)
    setup = w.setup(rng)
    train, test = w.rollout(setup, "train", rng), w.rollout(setup, "test", rng)
    q = w.queries(setup, train, test, rng)
    both = Rollout.concat([test, q.probe])
    step, delta = q.inputs["step"], q.inputs["target"].astype(int)
    assert (step >= test.n_steps).all()
    dest = both.obs["motor"][step].astype(int) + delta
    size = np.abs(delta).max(axis=1)
    assert ((size >= w.sensor_size) & (size <= w.query_max_step)).all()
    k = w.sensor_size
    ep = both.obs["episode"][step]
    seen = np.zeros((both.obs["episode"].max() + 1, w.grid, w.grid), bool)
    for e, (x, y) in zip(both.obs["episode"], both.obs["motor"].astype(int)):
        seen[e, y:y + k, x:x + k] = True
    assert not any(seen[e, y:y + k, x:x + k].any() for e, (x, y) in zip(ep, dest))
    # the destination lies on the start's own object, whole
    owners = both.episode_truth["owner"].reshape(-1, w.grid, w.grid)
    start_obj = both.truth["patch"][step]
    assert (start_obj > 0).all()
    assert all((owners[e, y:y + k, x:x + k] == o).all()
               for e, (x, y), o in zip(ep, dest, start_obj))
    vocab = q.inputs["outcomes"]
    grids = both.episode_truth["grid"].reshape(-1, w.grid, w.grid)
    for i in range(0, len(step), 7):
        x, y = dest[i]
        patch = grids[ep[i], y:y + k, x:x + k].ravel()
        o = q.answers["outcome"][i]
        if o < len(vocab):
            np.testing.assert_array_equal(vocab[o], patch)
        else:
            assert not (vocab == patch).all(axis=1).any()


@pytest.mark.parametrize("kind", ["squares", "noise"])
def test_retina_visual_field_map_is_what_the_fields_see(kind):
    w = Retina.from_params(dict(SMALL["retina"], kind=kind))
    _, r = _roll(w)
    fmap, pix = w.visual_field_map(), w.field_pixels()
    assert (fmap >= 0).sum() == 4 * 2 + 4 * 1     # straight saccades: 2 fields, diagonal: 1
    i = np.nonzero(r.obs["t"] > 0)[0]
    q = r.truth["saccade"][i]
    before, after = r.obs["sensor"][i - 1], r.obs["sensor"][i]
    for qq in range(8):
        sel = q == qq
        assert sel.any()
        for b in range(4):
            a = fmap[qq, b]
            if a >= 0:
                np.testing.assert_array_equal(after[sel][:, pix[b]], before[sel][:, pix[a]])
    # commands are the saccades, and the camera never leaves the scene
    np.testing.assert_array_equal(r.obs["command"][i], w.commands[q])
    assert r.obs["motor"].min() >= 0 and r.obs["motor"].max() <= w.scene_size - w.camera


def test_retina_scenes_are_squares_or_noise():
    rng = np.random.default_rng(0)
    sq = Retina().scenes(50, rng)
    no = Retina(kind="noise").scenes(50, rng)
    assert 0.05 < sq.mean() < 0.5 and abs(no.mean() - 0.5) < 0.01
    assert set(np.unique(sq)) <= {0, 1}


@pytest.mark.parametrize("cls", [Wall, Objects, Retina])
def test_rollouts_are_deterministic(cls):
    w = cls.from_params(SMALL[cls.name])
    _, a = _roll(w, seed=7)
    _, b = _roll(w, seed=7)
    _, c = _roll(w, seed=8)
    for k in a.obs:
        np.testing.assert_array_equal(a.obs[k], b.obs[k])
    assert not np.array_equal(a.obs["sensor"], c.obs["sensor"])


def test_parameters_are_validated_by_name():
    with pytest.raises(KeyError, match="unknown parameter 'nope'"):
        Wall.from_params({"nope": 1})
    with pytest.raises(TypeError, match="'n_walls'.*expects int"):
        Wall.from_params({"n_walls": "many"})
    with pytest.raises(ValueError, match="'p_env'"):
        Wall.from_params({"p_env": 2.0})
    with pytest.raises(ValueError, match="'kind'"):
        Retina.from_params({"kind": "stripes"})


def test_objects_local_walk_moves_by_small_steps_inside_the_grid():
    w = Objects.from_params(dict(SMALL["objects"], max_step=3))
    _, r = _roll(w)
    first = r.obs["t"] == 0
    assert np.abs(r.obs["command"][~first]).max() <= 3 and (r.obs["command"][first] == 0).all()
    assert r.obs["motor"].min() >= 0 and r.obs["motor"].max() <= w.stride * (w.side - 1)
    assert (r.obs["motor"] % w.stride == 0).all()
    np.testing.assert_array_equal(r.obs["command"][~first],
                                  np.diff(r.obs["motor"], axis=0)[~first[1:]])


def test_objects_noise_is_added_to_the_clean_reading():
    w = Objects.from_params(dict(SMALL["objects"], noise_sd=0.01, outcome_tolerance=0.1))
    _, r = _roll(w)
    diff = r.obs["sensor"] - r.truth["clean_sensor"]
    assert abs(diff.std() - 0.01) < 0.001 and abs(diff.mean()) < 0.001
    clean = Objects.from_params(SMALL["objects"])
    _, c = _roll(clean)
    np.testing.assert_array_equal(c.obs["sensor"], r.truth["clean_sensor"])
