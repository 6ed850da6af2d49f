"""The shortcut suite on today's standard datasets, scored with today's scorer.

Usage: python std_measure.py DATASET SEED [SEED...]  -> results/std/<dataset>_s<seed>.json
Each shortcut of shortcuts.SHORTCUTS runs on the instance (smcbench.dataset.in_memory, the
standard spec, so the data are the pinned datasets') and is scored by
smcbench.evaluation.scoring.score with the spec's alpha ("heldout"), as the evaluator does
(known-k track).  Also measured here:
* the query leak: the share of queries whose answer can be read off the test observations
  (``leak_*``: the lookup shortcut's hit rate, and how often its looked-up outcome is right);
* objects: the proposed class-balanced scores (metrics_proposed.py) of the shortcuts, the
  baselines (smcbench.baselines as is) and @truth / @marginal;
* retina: the proposed graded pixel-level visual-field score (metrics_proposed.py).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

import metrics_proposed as mp
import shortcuts
from smcbench.dataset import in_memory
from smcbench.evaluation.instance import Instance
from smcbench.evaluation.references import reference_outputs
from smcbench.evaluation.scoring import score
from smcbench.spec import resolve

OUT = Path(__file__).resolve().parent / "results" / "std"


def run(name: str, seed: int) -> dict:
    spec = resolve(name)
    ds = in_memory(spec, seed)
    inst = Instance(ds)
    world = ds.world
    train, test, queries = inst.train, inst.test, inst.queries
    desc, k = train.description, world.n_contingencies
    alpha = spec.evaluation["alpha"]
    rows: dict[str, dict] = {}
    answers = inst.answers

    def record(row: str, out: dict, t0: float) -> None:
        clean = {key: np.asarray(v) for key, v in out.items()
                 if key in ("labels_train", "labels_test", "log_proba", "visual_field_map")}
        m = score(inst, clean, alpha)
        r = {key: m.get(key) for key in ("ari", "ami", "visual_field_accuracy", "bits_gained")}
        r["seconds"] = round(time.time() - t0, 1)
        if world.name == "objects":
            r.update(mp.objects_scores(inst.test_truth.steps["patch"], clean["labels_test"]))
        if "log_proba" in clean:
            r["lookup_argmax_right"] = float(np.mean(clean["log_proba"].argmax(axis=1) == answers))
            r["lookup_hit"] = out.get("summary", {}).get("lookup_hit_rate")
        rows[row] = r
        print(name, seed, row, r, flush=True)

    for row, fn in shortcuts.SHORTCUTS.items():
        if world.name == "retina" and row.startswith("@shortcut-static-") and row != "@shortcut-static-kmeans":
            continue                         # the same unlabelled output on retina
        if world.name == "objects" and row in ("@shortcut-static-gmm", "@shortcut-static-feature",
                                               "@shortcut-static-radius", "@shortcut-static-knn-spectral"):
            continue                         # fall back to static k-means there
        t0 = time.time()
        record(row, fn(train, test, queries, desc, k, seed), t0)
    for ref in ("@truth", "@marginal"):
        t0 = time.time()
        record(ref, reference_outputs(ref, inst, seed), t0)
    if world.name == "objects":
        from smcbench.baselines.markov import MarkovClustering as Markov
        from smcbench.baselines.modularity import Modularity
        from smcbench.baselines.spectral import Spectral
        for label, cls in (("spectral", Spectral), ("markov", Markov), ("modularity", Modularity)):
            t0 = time.time()
            m = cls(seed=seed, n_contingencies=k).fit(train)
            record(label, {"labels_train": m.predict(train), "labels_test": m.predict(test)}, t0)
    leak = mp.query_leak(inst)
    return {"dataset": name, "seed": seed, "rows": rows, "leak": leak}


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    for s in sys.argv[2:]:
        res = run(sys.argv[1], int(s))
        (OUT / f"{sys.argv[1]}_s{s}.json").write_text(json.dumps(res, indent=1))
