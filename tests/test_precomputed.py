"""The evaluator's precomputed store: what a method's process reads instead of computing it."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
from threadpoolctl import threadpool_limits

from smcbench.dataset import open_folder
from smcbench.states import DEFAULT_N_STATES, KMeansStates, precompute_states, sensorimotor_features


def test_stored_states_and_assignments_are_what_sklearn_computes(small_instances, tmp_path,
                                                                 monkeypatch):
    monkeypatch.setenv("SMCBENCH_PRECOMPUTED", str(tmp_path / "store"))
    ds = open_folder(small_instances["wall"])
    train, test = ds.observations("train"), ds.observations("test")
    with threadpool_limits(1):
        fresh = KMeansStates(DEFAULT_N_STATES, seed=3).fit(sensorimotor_features(train))
        assert not fresh.cached_
        want = [fresh.kmeans_.predict((sensorimotor_features(o) - fresh.mean_) / fresh.scale_)
                for o in (train, test)]
    assert precompute_states(train, 3, 1, others=(test,)) == ["kmeans-states", "kmeans-transform"]
    assert len(list((tmp_path / "store").glob("*.npz"))) == 3      # the fit, two assignments
    with threadpool_limits(1):
        model = KMeansStates(DEFAULT_N_STATES, seed=3).fit(sensorimotor_features(train))
        assert model.cached_
        np.testing.assert_array_equal(model.states_, fresh.states_)
        for obs, labels in zip((train, test), want):
            np.testing.assert_array_equal(model.transform(sensorimotor_features(obs)), labels)
        # features the store does not hold are assigned by sklearn, as before
        shifted = sensorimotor_features(test)[::-1].copy()
        np.testing.assert_array_equal(model.transform(shifted), fresh.kmeans_.predict(
            (shifted - fresh.mean_) / fresh.scale_))


def test_a_method_process_reading_the_store_never_imports_sklearn(small_instances, tmp_path):
    """The point of the store for start-up: a baseline's run on a prepared instance imports
    neither scikit-learn nor the worlds (smcbench's package imports lazily)."""
    store = tmp_path / "store"
    env = dict(os.environ, SMCBENCH_PRECOMPUTED=str(store), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    prep = ("import sys; from smcbench.dataset import open_folder; "
            "from smcbench.states import precompute_states; ds = open_folder(sys.argv[1]); "
            "precompute_states(ds.observations('train'), 0, 1, others=(ds.observations('test'),))")
    subprocess.run([sys.executable, "-c", prep, str(small_instances["wall"])], env=env, check=True)
    # the method's side: observations as the child builds them (arrays, no smcbench.dataset)
    ds = open_folder(small_instances["wall"])
    arrays = {f"{s}.{c}": getattr(ds.observations(s), c) for s in ("train", "test")
              for c in ("t", "episode", "motor", "command", "sensor")}
    np.savez(tmp_path / "obs.npz", **arrays)
    (tmp_path / "description.json").write_text(json.dumps(ds.observations("train").description))
    run = ("import json, sys; import numpy as np; from smcbench.observations import Observations\n"
           "from baselines.spectral import Spectral\n"
           "z = np.load(sys.argv[1]); d = json.load(open(sys.argv[2]))\n"
           "obs = {s: Observations.adopt({c: z[f'{s}.{c}'] for c in ('t', 'episode', 'motor', "
           "'command', 'sensor')}, d) for s in ('train', 'test')}\n"
           "from baselines.modularity import Modularity\n"
           "m = Modularity(seed=0).fit(obs['train']); m.predict(obs['train']); m.predict(obs['test'])\n"
           "assert m.states_cached_\n"
           "heavy = sorted({n.split('.')[0] for n in sys.modules} & {'sklearn', 'pandas', 'mcap'})\n"
           "worlds = [n for n in sys.modules if n.startswith('smcbench.worlds')]\n"
           "print(json.dumps([heavy, worlds]))\n")
    out = subprocess.run([sys.executable, "-c", run, str(tmp_path / "obs.npz"),
                          str(tmp_path / "description.json")], env=env, check=True,
                         capture_output=True, text=True).stdout
    assert json.loads(out) == [[], []]
