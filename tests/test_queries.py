"""Prediction that cannot be looked up: probe episodes, counterfactual alpha, the two bounds."""
from __future__ import annotations

import numpy as np
import pytest

import lookups
from conftest import SMALL
from smcbench.dataset import in_memory
from smcbench.evaluation.instance import Instance
from smcbench.evaluation.references import REFERENCES, reference_outputs
from smcbench.evaluation.scoring import score
from smcbench.spec import resolve

WORLDS = ("wall", "objects", "retina", "retina-noise")
#: bits a look-up may gain by chance on a few hundred queries (it gains exactly 0 if it
#: answers nothing; its mixing weight is chosen in hindsight, so noise can only add)
LOOKUP_TOLERANCE = 0.02


@pytest.fixture(scope="module")
def instances():
    # objects needs more train scenes than the common small instance for @truth to beat the
    # marginal on probe queries (its contexts are the moves)
    params = dict(SMALL, objects=resolve("objects").make_world(0).quick_overrides)
    return {name: Instance(in_memory(resolve(name, params[name]), 0)) for name in WORLDS}


def _bits(inst, name):
    return score(inst, reference_outputs(name, inst, 0), "heldout")["bits_gained"]


def test_simulator_is_a_reference_row_with_its_own_distribution(instances):
    assert "@simulator" in REFERENCES
    inst = instances["wall"]
    out = reference_outputs("@simulator", inst, 0)
    lp = out["log_proba"]
    assert lp.shape == (len(inst.queries), inst.queries.n_outcomes) and np.isfinite(lp).all()
    np.testing.assert_allclose(np.exp(lp).sum(axis=1), 1.0)
    assert score(inst, out, "heldout")["predictor"] == "the world's simulator"


@pytest.mark.parametrize("name", WORLDS)
def test_truth_sits_between_the_marginal_and_the_simulator(instances, name):
    inst = instances[name]
    marginal, truth, simulator = (_bits(inst, r) for r in ("@marginal", "@truth", "@simulator"))
    assert marginal == 0.0
    assert 0.0 < truth < simulator, (marginal, truth, simulator)


@pytest.mark.parametrize("name", WORLDS)
def test_queries_are_asked_on_probe_episodes_after_the_test_episodes(instances, name):
    inst = instances[name]
    test, q = inst.test, inst.queries
    probe_episodes = np.unique(test.episode[q.step])
    n_test = inst.world.split_size("test") if inst.world.size_unit != "steps" else None
    if n_test is not None:                 # scenes: the probes come after the split's own
        assert probe_episodes.min() >= n_test
    else:
        assert q.step.min() >= inst.world.test_steps
    assert (np.diff(test.episode) >= 0).all()          # episodes stay contiguous


@pytest.mark.parametrize("name", WORLDS)
def test_a_lookup_of_the_destination_in_the_test_observations_gains_nothing(instances, name):
    inst = instances[name]
    world, queries, answers = inst.world, inst.queries, inst.answers
    train, test = inst.view
    marginal = world.implied_log_proba(
        train, test, world.structure_free_outputs(len(train), len(test)), queries, answers,
        "heldout")
    extra = ({"position": inst.test_truth.steps["position"]}
             if "position" in inst.test_truth.steps else {})
    found = lookups.LOOKUPS[world.name](world, test, queries, **extra)
    bits, hit = lookups.lookup_bits(*found["exact"], answers, marginal)
    assert hit == 0.0 and bits < 1e-12                  # the destination is never observed
    bits, _ = lookups.lookup_bits(*found["nearest"], answers, marginal)
    truth = _bits(inst, "@truth")
    if world.name == "retina":
        # the nearest image is the probe's own, the scene's only one: its field b tells of field
        # b after the saccade only through the scene's smoothness and, with saccades shorter
        # than a field, the part of field b's content that stays inside it (2 of 5 columns at
        # 3 px): never the destination itself, and well below the truth's map
        assert bits < 0.5 * truth
        # pieced together with the camera's geometry, the image gives exactly the fields the
        # visual-field map carries over (4 of 8 per straight saccade, 1 of 4 per diagonal one)
        rebuilt, hit = lookups.lookup_bits(*found["rebuilt"], answers, marginal)
        assert abs(hit - 0.375) < 0.05
        assert rebuilt < _bits(inst, "@simulator")
    else:
        assert bits <= LOOKUP_TOLERANCE


def test_wall_probe_never_reads_near_its_targets(instances):
    inst = instances["wall"]
    w, test, q = inst.world, inst.test, inst.queries
    win = lookups.episode_windows(test.episode, q.step)
    motor = test.motor[np.maximum(win, 0), 0]
    gap = np.abs(motor - q.target[:, :1]).min(axis=1)
    assert (gap >= w.probe_margin - w.probe_window * 0).all() and (win >= 0).all()
    assert (test.t[q.step] == w.probe_steps - 1).all()  # asked at the probe's last step


def test_wall_alpha_is_chosen_on_counterfactual_pairs_so_sensor_labels_lose_little():
    # the paper's flat wall, where same-step alpha gave sensor-quantile labels -7.9 bits
    inst = Instance(in_memory(resolve("wall-paper", SMALL["wall"]), 0))
    train, test = inst.train, inst.test
    edges = np.quantile(train.sensor[:, 0], np.linspace(0, 1, inst.world.n_walls + 1)[1:-1])
    out = {"labels_train": np.searchsorted(edges, train.sensor[:, 0]),
           "labels_test": np.searchsorted(edges, test.sensor[:, 0])}
    m = score(inst, out, "heldout")
    assert m["alpha"] > 1e-3 and m["bits_gained"] > -0.5, m


def test_objects_predictor_is_told_the_move():
    from smcbench.observations import Observations, Queries
    from smcbench.worlds import Objects
    w = Objects.from_params(SMALL["objects"])
    x, a, b = (np.full(9, v, np.float32) for v in (0.1, 0.2, 0.3))
    # from patch x, the move (+3, 0) always reaches patch a and (-3, 0) patch b
    n = 40
    move = np.where(np.arange(n) % 2 == 0, 3.0, -3.0)
    sensor = np.stack([x if t == 0 else (a if m > 0 else b)
                       for m in move for t in (0, 1)])
    command = np.zeros((2 * n, 2))
    command[1::2, 0] = move
    obs = Observations(t=np.tile([0, 1], n), episode=np.repeat(np.arange(n), 2),
                       motor=np.full((2 * n, 2), 10.0), command=command, sensor=sensor)
    q = Queries(step=np.zeros(n, np.int64), target=command[1::2], n_outcomes=3,
                alphabet={"outcomes": np.stack([a, b])})
    answers = np.where(move > 0, 0, 1)
    out = {"labels_train": np.zeros(2 * n, np.int64), "labels_test": np.zeros(2 * n, np.int64)}
    lp = w.implied_log_proba(obs, obs, out, q, answers, "heldout")
    assert lp.mean() > np.log(0.9)       # ignoring the move, the best is log(1/2)


def test_wall_simulator_integrates_the_sensor_noise_over_the_bins():
    from smcbench.worlds import Wall

    flat = {**SMALL["wall"], "relief_sd": 0.0, "noise_sd": 0.0}
    w = Wall.from_params({**flat, "noise_sd": 0.05})
    theta = np.linspace(-0.7, 0.7, 9)
    wall = np.arange(9) % w.n_walls
    lp = w.reading_log_proba({}, theta, wall)
    np.testing.assert_allclose(np.exp(lp).sum(axis=1), 1.0)
    rng = np.random.default_rng(0)
    draws = np.minimum(w.mean_reading({}, theta, wall)[:, None]
                       + rng.normal(0, 0.05, (9, 20000)), w.s_max)
    freq = np.stack([np.bincount(w.outcome_bin(d), minlength=w.n_outcome_bins) for d in draws])
    np.testing.assert_allclose(np.exp(lp), freq / 20000, atol=0.015)
    flat = Wall.from_params(flat).reading_log_proba({}, theta, wall)
    assert (np.exp(flat).max(axis=1) > 1 - 1e-6).all()          # noise-free: a point mass
