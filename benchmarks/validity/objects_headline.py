"""The objects headline (balanced recovery) against ARI over all scored steps, per row.

Usage: python objects_headline.py DATASET SEED [SEED...]  (DATASET: objects, objects-local,
objects-noisy) -> results/objects_headline/<dataset>_s<seed>.json.  Rows: the shortcuts that
return labels (shortcuts.py), the evaluator's reference rows, the three baselines (known-k).
Only the recovery scores are computed (no queries are scored), on the scored steps the world
chooses, exactly as smcbench.evaluation.scoring does.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

import shortcuts
from smcbench import metrics
from smcbench.dataset import in_memory
from smcbench.evaluation.instance import Instance
from smcbench.evaluation.references import reference_outputs
from smcbench.spec import resolve

OUT = Path(__file__).resolve().parent / "results" / "objects_headline"
SHORTCUT_ROWS = ("@shortcut-static-kmeans", "@shortcut-static-recurring", "@shortcut-sensor",
                 "@shortcut-time")
REFERENCE_ROWS = ("@truth", "@state-majority", "@chance", "@marginal")


def run(name: str, seed: int) -> dict:
    from smcbench.baselines.markov import MarkovClustering
    from smcbench.baselines.modularity import Modularity
    from smcbench.baselines.spectral import Spectral
    inst = Instance(in_memory(resolve(name), seed))
    world, scored = inst.world, inst.scored
    train, test = inst.train, inst.test
    k = world.n_contingencies
    rows: dict[str, dict] = {}

    def record(row: str, labels_test: np.ndarray, t0: float) -> None:
        lab = np.asarray(labels_test)[scored.mask]
        r = {"ari": metrics.ari(scored.labels, lab), **world.recovery_metrics(scored.labels, lab),
             "seconds": round(time.time() - t0, 1)}
        rows[row] = r
        print(name, seed, row, r, flush=True)

    for row in SHORTCUT_ROWS:
        t0 = time.time()
        out = shortcuts.SHORTCUTS[row](train, test, inst.queries, train.description, k, seed)
        record(row, out["labels_test"], t0)
    for row in REFERENCE_ROWS:
        t0 = time.time()
        record(row, reference_outputs(row, inst, seed)["labels_test"], t0)
    for row, cls in (("spectral", Spectral), ("markov", MarkovClustering),
                     ("modularity", Modularity)):
        t0 = time.time()
        record(row, cls(seed=seed, n_contingencies=k).fit(train).predict(test), t0)
    return {"dataset": name, "seed": seed, "rows": rows}


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    for s in sys.argv[2:]:
        res = run(sys.argv[1], int(s))
        (OUT / f"{sys.argv[1]}_s{s}.json").write_text(json.dumps(res, indent=1))
