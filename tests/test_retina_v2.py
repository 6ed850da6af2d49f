"""Retina v2: a hidden body (counts and saccade ids only) and the graded pixel-map score."""
from __future__ import annotations

import numpy as np
import pytest

from smcbench import metrics
from smcbench.dataset import in_memory
from smcbench.evaluate import run_one
from smcbench.evaluation.outputs import Expected, OutputError, check_outputs
from smcbench.methods import MethodSpec
from smcbench.spec import resolve
from smcbench.worlds.retina import Retina

from conftest import ROOT, SMALL

#: big enough for the per-saccade correlations (~500 transitions per saccade), still fast
MEDIUM = {"train_scenes": 40, "test_scenes": 10, "saccades_per_scene": 100, "n_queries": 500}

DESCRIPTION_ONLY = '''
import numpy as np

class DescriptionOnly:
    """Reads the description and the command ids, never a pixel: the best such map is -1."""
    def __init__(self, seed=0, n_contingencies=None):
        self.seed = seed
    def fit(self, obs):
        d = obs.description
        self.shape_ = (int(d["n_commands"]), int(d["n_pixels"]))
        self.ids_ = np.unique(obs.command[:, 0])
        return self
    def predict(self, obs):
        return np.zeros(len(obs), np.int64)
    def pixel_map(self):
        return np.full(self.shape_, -1, np.int64)

class Guess(DescriptionOnly):
    """Reads no pixel either, and guesses the paper's geometry in row-major order."""
    def pixel_map(self):
        from smcbench.worlds.retina import Retina
        return Retina(saccade=3).pixel_map()
'''


@pytest.fixture(scope="module")
def methods_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("methods") / "desc_methods.py"
    path.write_text(DESCRIPTION_ONLY)
    return path


@pytest.fixture(scope="module")
def v2():
    return {name: in_memory(resolve(name, MEDIUM), 0) for name in ("retina", "retina-noise")}


def agent_truth(ds) -> np.ndarray:
    w = ds.world
    return w.map_to_agent(w.pixel_map(), ds.truth("train").setup["pixel_source"])


def test_the_hidden_body_tells_counts_only():
    w = resolve("retina").make_world(0)
    assert w.body_hidden and w.saccade == 3
    d = w.description()
    assert {"fields", "commands", "command_names", "motor_low", "motor_high"}.isdisjoint(d)
    assert (d["n_commands"], d["n_pixels"], d["n_fields"]) == (8, 100, 4)
    assert not any("_" in name for name in d["sensor_names"])           # no coordinates
    ds = in_memory(resolve("retina", SMALL["retina"]), 0)
    obs = ds.observations("train")
    assert obs.motor.shape == (len(obs), 0) and obs.command.shape == (len(obs), 1)
    ids = obs.command[:, 0]
    assert set(np.unique(ids)) <= set(range(-1, 8)) and (ids[obs.t == 0] == -1).all()
    src = ds.truth("train").setup["pixel_source"]
    assert sorted(src) == list(range(100)) and not np.array_equal(src, np.arange(100))


def test_pixel_map_score_is_chance_corrected():
    truth = Retina(saccade=3).pixel_map()
    none = np.full_like(truth, -1)
    half = truth.copy()
    half[4:] = -1                     # right on N, NE, E, SE; says nothing on the others
    assert metrics.pixel_map_score(truth, truth) == 1.0
    assert metrics.pixel_map_score(none, truth) == 0.0
    assert metrics.pixel_map_score(half, truth) == pytest.approx(0.5)
    claims = np.where(truth < 0, 0, truth)        # a source claimed where there is none costs
    assert metrics.pixel_map_score(claims, truth) < 1.0
    wrong = np.where(truth >= 0, (truth + 1) % 100, -1)   # a wrong source costs as abstaining
    wrong[:4] = truth[:4]
    assert metrics.pixel_map_score(wrong, truth) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="shape"):
        metrics.pixel_map_score(truth[:4], truth)


def test_field_maps_expand_to_the_true_pixel_map_at_one_field_width():
    w = Retina()
    pm = metrics.expand_field_map(w.visual_field_map(), w.field_pixels(), w.n_pixels)
    np.testing.assert_array_equal(pm, w.pixel_map())


def test_maps_move_between_the_agent_and_the_camera_order():
    w = Retina(saccade=3, body_hidden=True)
    src = np.random.default_rng(1).permutation(100)
    agent = w.map_to_agent(w.pixel_map(), src)
    np.testing.assert_array_equal(w.map_to_camera(agent, src), w.pixel_map())


def test_description_only_scores_the_structure_free_value_and_the_truth_one(v2, methods_file):
    for name, ds in v2.items():
        rows = {m: run_one(MethodSpec(m), ds, "known-k", 0)["metrics"]
                for m in ("@truth", "@marginal", f"{methods_file}:DescriptionOnly",
                          f"{methods_file}:Guess")}
        desc = rows[f"{methods_file}:DescriptionOnly"]
        assert desc["pixel_map_score"] == rows["@marginal"]["pixel_map_score"] == 0.0
        assert desc["bits_gained"] == pytest.approx(0.0, abs=1e-9)
        assert rows["@truth"]["pixel_map_score"] == 1.0 and rows["@truth"]["bits_gained"] > 0.3
        # the paper's geometry, guessed without a pixel, is wrong in the instance's pixel order
        assert rows[f"{methods_file}:Guess"]["pixel_map_score"] < 0.05


def test_a_half_right_map_scores_half(v2):
    from smcbench.evaluation.instance import Instance
    from smcbench.evaluation.scoring import score
    ds = v2["retina"]
    half = agent_truth(ds)
    half[4:] = -1
    n_train, n_test = len(ds.observations("train")), len(ds.observations("test"))
    m = score(Instance(ds), {"labels_train": np.zeros(n_train, np.int64),
                             "labels_test": np.zeros(n_test, np.int64), "pixel_map": half}, 0.5)
    assert m["pixel_map_score"] == pytest.approx(0.5)
    assert m["bits_gained"] > 0


def test_the_baselines_pixel_map_beats_a_description_only_method(v2):
    import sys
    sys.path.insert(0, str(ROOT))
    from baselines.spectral import Spectral
    for name, ds in v2.items():
        model = Spectral(seed=0, n_contingencies=4).fit(ds.observations("train"))
        assert model.form_ == "pixels"
        score = metrics.pixel_map_score(model.pixel_map(), agent_truth(ds))
        assert score > 0.95, (name, score)          # description-only: 0.0
        rec = run_one(MethodSpec("spectral"), ds, "known-k", 0)["metrics"]
        assert rec["pixel_map_score"] == pytest.approx(score)
        assert rec["bits_gained"] > 0.3


def test_the_paper_setting_keeps_the_fields_pipeline_exact():
    for name in ("retina-paper", "retina-noise-paper"):
        spec = resolve(name, SMALL[name.removesuffix("-paper")])
        assert spec.role == "paper" and spec.version == "1"
        w = spec.make_world(0)
        assert not w.body_hidden and w.saccade == 5 and w.map_shape == (8, 4)
        assert w.pixel_map_shape is None and "fields" in w.description()


EXPECTED = Expected(n_train=3, n_test=2, n_queries=1, n_outcomes=2, pixel_map_shape=(8, 100))
GOOD = {"labels_train": np.zeros(3, np.int64), "labels_test": np.zeros(2, np.int64)}


@pytest.mark.parametrize("bad, rule", [
    (None, "define pixel_map()"),
    (np.zeros((8, 100)), "integer numpy.ndarray"),
    (np.zeros((8, 99), np.int64), r"shape \(8, 100\)"),
    (np.full((8, 100), 100, np.int64), r"\[-1, 100\)"),
    (np.full((8, 100), -2, np.int64), r"\[-1, 100\)"),
    ([[0] * 100] * 8, "integer numpy.ndarray"),
])
def test_malformed_pixel_maps_are_refused_in_one_line(bad, rule):
    outputs = dict(GOOD) if bad is None else dict(GOOD, pixel_map=bad)
    with pytest.raises(OutputError, match=rule) as err:
        check_outputs(outputs, EXPECTED)
    assert "pixel_map()" in str(err.value) and "\n" not in str(err.value)
    ok = check_outputs(dict(GOOD, pixel_map=np.full((8, 100), -1, np.int32)), EXPECTED)
    assert ok["pixel_map"].dtype == np.int64
