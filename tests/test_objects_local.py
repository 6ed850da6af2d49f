"""objects-local: a local walk over the objects world, whose prediction score must reward
telling the objects apart, not knowing where on an object the sensor is.

Two things made it reward the latter: an outcome alphabet of the patches recurring in half the
train scenes (a local walk sees a given tile in a minority of scenes, so only the pool tiles
every object holds were left) and a move-only context (with one-lattice-step moves repeated
from every tile, one group per tile predicts each outcome exactly).  Given the reading, only
queries from a tile several objects hold can tell labellings apart, so the queries start there.
"""
import numpy as np
import pytest

from smcbench import metrics
from smcbench.dataset import in_memory
from smcbench.evaluation.instance import Instance
from smcbench.spec import resolve
from smcbench.worlds import Objects
from smcbench.worlds.base import Rollout

from conftest import SMALL

LOCAL = {"train_scenes": 80, "test_scenes": 10, "n_queries": 1000}


def _instance(**params) -> Instance:
    return Instance(in_memory(resolve("objects-local", dict(LOCAL, **params)), 0))


def _bits(inst: Instance, outputs) -> float:
    train, test = inst.view
    lp = inst.world.implied_log_proba(train, test, outputs, inst.queries, inst.answers, "heldout")
    return metrics.bits_gained(metrics.mean_log_likelihood(lp), inst.marginal("heldout")[0])


def _outputs(inst: Instance) -> dict[str, dict[str, np.ndarray]]:
    """@truth, @state-majority and one group per distinct reading (where on an object)."""
    train, test = inst.view
    tt, st = inst.train_truth.steps, inst.test_truth.steps
    w = inst.world
    both = np.ascontiguousarray(np.concatenate([train.sensor, test.sensor]))
    _, tile = np.unique(both.view(np.dtype((np.void, both.dtype.itemsize * both.shape[1]))),
                        return_inverse=True)
    tile = tile.ravel().astype(np.int64)
    return {"truth": w.truth_outputs(tt, st, len(train), len(test)),
            "state-majority": w.state_majority_outputs(train, test, tt, 0),
            "tile": {"labels_train": tile[:len(train)], "labels_test": tile[len(train):]}}


@pytest.fixture(scope="module")
def local() -> Instance:
    return _instance()


def test_the_spec_asks_for_the_reading_in_the_context_and_shared_starts():
    w = resolve("objects-local").make_world(0)
    assert w.max_step == 3 and w.context_reading and w.query_shared_starts
    standard = resolve("objects").make_world(0)
    assert not standard.context_reading and not standard.query_shared_starts


def test_every_query_starts_on_a_tile_several_objects_hold(local):
    w, test = local.world, local.test
    textures = np.asarray(local.train_truth.setup["textures"]).reshape(-1, w.object_size,
                                                                       w.object_size)
    tiles, offsets = w.object_patches(w.quantise(textures))
    holders = {r.tobytes(): n for r, n in zip(np.ascontiguousarray(tiles),
                                             (offsets[:, :, 0] >= 0).sum(axis=1))}
    starts = np.ascontiguousarray(test.sensor[local.queries.step])
    assert len(starts) == LOCAL["n_queries"]
    assert all(holders.get(r.tobytes(), 0) > 1 for r in starts)


def test_shared_starts_need_a_pool():
    with pytest.raises(ValueError, match="'query_shared_starts'"):
        Objects.from_params({"query_shared_starts": True, "shared_tiles": 0.0})


def test_a_local_walk_keeps_every_object_tile_in_the_alphabet_and_no_background(local):
    w, train = local.world, local.train
    vocab = local.queries.alphabet["outcomes"]
    textures = np.asarray(local.train_truth.setup["textures"]).reshape(-1, w.object_size,
                                                                       w.object_size)
    tiles, _ = w.object_patches(w.quantise(textures))
    keys = {r.tobytes() for r in np.ascontiguousarray(tiles)}
    held = [r.tobytes() in keys for r in np.ascontiguousarray(vocab)]
    assert all(held), "a patch no object holds entered the alphabet"
    label = np.asarray(local.train_truth.steps["patch"])
    seen = {r.tobytes() for r in np.ascontiguousarray(train.sensor[label > 0])}
    assert len(vocab) >= 0.9 * len(seen) > w.n_shared


def test_the_alphabet_counts_positions_not_scenes():
    w = Objects.from_params(dict(LOCAL, max_step=3, query_max_step=3))
    sensor = np.repeat(np.eye(4, 9, dtype=np.float32), 3, axis=0)   # 4 patches, 3 reads each
    motor = np.array([[0, 0], [3, 0], [6, 0],        # patch 0: three positions -> kept
                      [0, 3], [0, 3], [0, 3],        # patch 1: one position, three scenes
                      [3, 3], [6, 6], [3, 3],        # patch 2: two positions
                      [9, 0], [9, 3], [9, 6]], float)  # patch 3: three positions -> kept
    obs = {"sensor": sensor, "motor": motor, "episode": np.arange(12) % 3}
    train = Rollout(obs=obs, truth={}, episode_truth={})
    np.testing.assert_array_equal(w.vocabulary(train), sensor[[0, 9]])


def test_given_the_reading_only_which_object_earns_bits(local):
    bits = {name: _bits(local, out) for name, out in _outputs(local).items()}
    assert bits["truth"] > 0.8
    # a labelling that is a function of the reading adds nothing to the reading
    assert bits["state-majority"] < 0.02 and bits["tile"] < 0.02


def test_without_the_reading_where_on_an_object_beats_which_object():
    inst = _instance(context_reading=False)
    bits = {name: _bits(inst, out) for name, out in _outputs(inst).items()}
    assert bits["tile"] > bits["truth"] + 2.0
