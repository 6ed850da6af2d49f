"""The objects world v3: a lattice sensor over tiled objects that share a pool of tiles.

A single reading must not tell the objects apart (a pool tile is in every object), while its
transitions do (each object holds the pool in its own arrangement); the single-reading bound
must be exactly what one reading and its position allow.
"""
import numpy as np
import pytest

from smcbench.observations import Observations
from smcbench.worlds import Objects

from conftest import SMALL


def _tiles(w: Objects, textures: np.ndarray) -> np.ndarray:
    """(n_objects, n_tiles, k*k): each object's tiles in row-major order."""
    k, per = w.sensor_size, w.object_size // w.sensor_size
    t = textures.reshape(w.n_objects, per, k, per, k).transpose(0, 1, 3, 2, 4)
    return t.reshape(w.n_objects, per * per, k * k)


def _keys(rows: np.ndarray) -> set[bytes]:
    return {r.tobytes() for r in np.ascontiguousarray(rows)}


def test_every_object_holds_the_pool_once_in_its_own_arrangement():
    w = Objects()
    setup = w.setup(np.random.default_rng(0))
    tiles = _tiles(w, setup["textures"])
    assert w.n_shared == 9 and w.n_tiles == 36
    per_object = [_keys(t) for t in tiles]
    assert all(len(s) == w.n_tiles for s in per_object)        # no tile twice in one object
    pool = set.intersection(*per_object)
    assert len(pool) == w.n_shared
    # the other tiles belong to one object only
    for a in range(w.n_objects):
        others = set.union(*(per_object[b] for b in range(w.n_objects) if b != a))
        assert len(per_object[a] - others) == w.n_tiles - w.n_shared
    # ... and the arrangements differ: a pool tile's right-hand neighbour depends on the object
    slots = [{t.tobytes(): i for i, t in enumerate(obj)} for obj in tiles]
    where = np.array([[s[key] for key in sorted(pool)] for s in slots])   # (n_obj, n_shared)
    assert all(len(set(col)) > 1 for col in where.T)


def test_the_paper_setting_has_no_pool_and_an_overlapping_sensor():
    w = Objects(stride=1, shared_tiles=0.0, grid=40, object_size=10)
    assert w.side == 38 and w.n_shared == 0
    setup = w.setup(np.random.default_rng(0))
    r = w.rollout(setup, "test", np.random.default_rng(2))
    assert (r.truth["patch"] == -1).any()          # patches straddle edges again


def test_readings_never_overlap_and_every_reading_is_pure():
    w = Objects.from_params(SMALL["objects"])
    rng = np.random.default_rng(1)
    setup = w.setup(rng)
    r = w.rollout(setup, "train", rng)
    assert (r.obs["motor"] % w.sensor_size == 0).all()
    assert (r.episode_truth["positions"] % w.stride == 0).all()
    assert (r.truth["patch"] >= 0).all()           # objects sit on the lattice: nothing straddles
    cmd = r.obs["command"][r.obs["t"] > 0]
    assert (cmd % w.stride == 0).all() and (np.abs(cmd).max(axis=1) > 0).all()


@pytest.mark.parametrize("bad, key", [({"stride": 4}, "stride"), ({"object_size": 10}, "stride"),
                                      ({"stride": 1}, "shared_tiles"), ({"levels": 1}, "levels"),
                                      ({"query_max_step": 4}, "query_max_step"),
                                      ({"max_step": 2}, "max_step")])
def test_lattice_parameters_are_validated_by_name(bad, key):
    with pytest.raises(ValueError, match=f"'{key}'"):
        Objects.from_params(dict(SMALL["objects"], **bad))


def test_grey_levels_and_noise_move_readings_by_a_level():
    w = Objects.from_params(dict(SMALL["objects"], levels=8, noise_sd=0.01,
                                 outcome_tolerance=0.2))
    rng = np.random.default_rng(2)
    setup = w.setup(rng)
    r = w.rollout(setup, "train", rng)
    levels = (np.arange(8) + 0.5) / 8
    assert np.isin(r.obs["sensor"], levels.astype(np.float32)).all()
    assert np.isin(r.truth["clean_sensor"], levels.astype(np.float32)).all()
    moved = r.obs["sensor"] != r.truth["clean_sensor"]
    assert 0.03 < moved.mean() < 0.1                               # ~ 0.8 sd levels per element
    assert (np.abs(r.obs["sensor"] - r.truth["clean_sensor"])[moved] == pytest.approx(1 / 8))
    clean_rows = ~moved.any(axis=1)
    assert 0.4 < clean_rows.mean() < 0.7                           # exact identity: about half


def _bound(w: Objects, seed: int = 3):
    rng = np.random.default_rng(seed)
    setup = w.setup(rng)
    r = w.rollout(setup, "train", rng)
    obs = Observations(**r.obs, description=w.description())
    return setup, r, w.single_reading_bound(w.setup_truth(setup), obs, r.truth)


def test_single_reading_bound_is_the_truth_without_a_pool():
    w = Objects.from_params(dict(SMALL["objects"], shared_tiles=0.0))
    _, r, bound = _bound(w)
    np.testing.assert_array_equal(bound, r.truth["patch"])


def test_single_reading_bound_cannot_tell_which_object_holds_a_pool_tile():
    w = Objects.from_params(SMALL["objects"])
    setup, r, bound = _bound(w)
    truth = r.truth["patch"]
    tiles = _tiles(w, setup["textures"])
    pool = set.intersection(*(_keys(t) for t in tiles))
    on_pool = np.array([row.tobytes() in pool for row in r.obs["sensor"]])
    assert on_pool.any() and ((truth > 0) & ~on_pool).any()
    np.testing.assert_array_equal(bound[~on_pool], truth[~on_pool])   # own tiles: exact
    # pool tiles: several objects read the same, the bound is wrong on a good share of them
    assert len(np.unique(truth[on_pool])) == w.n_objects
    wrong = np.mean(bound[on_pool] != truth[on_pool])
    assert 0.2 < wrong < 0.9
    # the bound is a function of (reading, position): the same pair always gets the same label
    key = [row.tobytes() + m.tobytes() for row, m in zip(r.obs["sensor"], r.obs["motor"])]
    first: dict[bytes, int] = {}
    for kk, b in zip(key, bound):
        assert first.setdefault(kk, b) == b


def test_single_reading_bound_reads_noisy_readings_through_the_tolerance():
    w = Objects.from_params(dict(SMALL["objects"], shared_tiles=0.0, levels=8, noise_sd=0.01,
                                 outcome_tolerance=0.2))
    _, r, bound = _bound(w)
    assert np.mean(bound == r.truth["patch"]) > 0.995
