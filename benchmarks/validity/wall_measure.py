"""Measure every wall method on one setting and seed: writes results/wall/<setting>_s<seed>.json.

Usage: python wall_measure.py SETTING SEED [SEED...] [--only-shortcuts]   (settings: SETTINGS)
Methods: the spectral baseline (baselines/spectral.py as is), the shortcut suite (shortcuts.py),
the single-reading bound (reliefwall.bayes_single_reading), a lag-20 transition partition of K = 1000
k-means states and a sticky HMM initialised from it (temporal.py).  Scores: test ARI (smcbench.metrics.ari) and
bits gained over the marginal (smcbench.evaluation.scoring.score, alpha "heldout", as the
evaluator calls it).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import reliefwall  # noqa: E402
import shortcuts  # noqa: E402
import temporal  # noqa: E402

reliefwall.install()
from smcbench import metrics  # noqa: E402
from smcbench.dataset import in_memory  # noqa: E402
from smcbench.evaluation.instance import Instance  # noqa: E402
from smcbench.evaluation.scoring import score  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

FLAT = {"relief_sd": 0.0, "d_min": 1.0, "d_max": 3.0, "s_max": 3.8}
SETTINGS: dict[str, tuple[str, dict]] = {
    "flat": ("wall", FLAT),                                     # today's wall (d / cos theta)
    "relief": ("wall", {}),                                     # sd 0.25, scale 0.15, noise 0
    "relief-noise": ("wall", {"noise_sd": 0.01}),
    "relief-noise0.003": ("wall", {"noise_sd": 0.003}),
    "relief-noise0.02": ("wall", {"noise_sd": 0.02}),
    "relief-smooth": ("wall", {"relief_scale": 0.3}),
    "relief-strong": ("wall", {"relief_sd": 0.4}),
}
for r in ("0.01", "0.1", "0.3", "0.6", "1"):
    SETTINGS[f"sweep-{r}"] = (f"wall-sweep-{r}", {"noise_sd": 0.01})
    SETTINGS[f"flat-sweep-{r}"] = (f"wall-sweep-{r}", FLAT)
    SETTINGS[f"sweep0-{r}"] = (f"wall-sweep-{r}", {})          # the relief, noise-free

OUT = Path(__file__).resolve().parent / "results" / "wall"

SHORTCUT_ROWS = ["@shortcut-static-kmeans", "@shortcut-static-gmm", "@shortcut-static-feature",
                 "@shortcut-static-radius", "@shortcut-static-knn-spectral", "@shortcut-sensor",
                 "@shortcut-time", "@shortcut-lookup"]


def run(setting: str, seed: int, only_shortcuts: bool = False) -> dict:
    name, over = SETTINGS[setting]
    ds = in_memory(resolve(name, over), seed)
    inst = Instance(ds)
    world = ds.world
    train, test, queries = inst.train, inst.test, inst.queries
    truth = inst.test_truth.steps["wall"]
    k = world.n_contingencies
    desc = train.description
    rows: dict[str, dict] = {}

    def record(method: str, out: dict, t0: float) -> None:
        clean = {key: out[key] for key in ("labels_train", "labels_test", "log_proba") if key in out}
        m = score(inst, clean, "heldout")
        rows[method] = {"ari": metrics.ari(truth, out["labels_test"]), "bits": m["bits_gained"],
                        "seconds": round(time.time() - t0, 1)}
        print(setting, seed, method, rows[method], flush=True)

    result = {"setting": setting, "dataset": name, "overrides": over, "seed": seed,
              "params": world.params(), "rows": rows}
    for row in SHORTCUT_ROWS:
        t0 = time.time()
        record(row, shortcuts.SHORTCUTS[row](train, test, queries, desc, k, seed), t0)
    if only_shortcuts:
        return result
    t0 = time.time()
    from smcbench.baselines.spectral import Spectral
    model = Spectral(seed=seed, n_contingencies=k).fit(train)
    record("spectral", {"labels_train": model.predict(train), "labels_test": model.predict(test)}, t0)
    t0 = time.time()
    setup = inst.train_truth.setup
    b_test = reliefwall.bayes_single_reading(world, setup, test.motor, test.sensor)
    b_train = reliefwall.bayes_single_reading(world, setup, train.motor, train.sensor)
    record("@bound-single-reading", {"labels_train": b_train, "labels_test": b_test}, t0)
    t0 = time.time()
    lag = temporal.lag_partition(train, test, k, seed, lags=(20,), n_states=1000)
    record("lag20-spectral-K1000", lag, t0)
    t0 = time.time()
    hmm = temporal.sticky_hmm(train, test, k, seed, init=lag, n_states=1000, n_iter=15)
    record("sticky-hmm-K1000", hmm, t0)
    return result


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    args = sys.argv[1:]
    only = "--only-shortcuts" in args      # recompute the shortcut rows of existing results
    args = [a for a in args if a != "--only-shortcuts"]
    setting = args[0]
    for s in args[1:]:
        path = OUT / f"{setting}_s{s}.json"
        res = run(setting, int(s), only)
        if only and path.exists():
            old = json.loads(path.read_text())
            old["rows"].update(res["rows"])
            res = old
        path.write_text(json.dumps(res, indent=1))
