"""A curve-tracing single-reading adversary for the relief wall (tangent-aware graph clustering).

Usage: python adversary.py SETTING SEED [SEED...]  -> appends rows "@shortcut-static-tangent"
to results/wall/<setting>_s<seed>.json (the other rows are untouched).

Each train reading (subsample) gets a local slope ds/dθ from its very close neighbours; two
readings are linked when each lies on the other's local line (within ``tol``) and their slopes
agree, so curves that cross at different slopes are cut apart at the crossing.  The graph's
spectral partition (k groups) labels the subsample; every other reading takes the label of its
nearest subsample reading.  Only single readings are used, no order, no truth.
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

import reliefwall  # noqa: E402
import shortcuts  # noqa: E402

reliefwall.install()
from smcbench import metrics, partition  # noqa: E402
from smcbench.dataset import in_memory  # noqa: E402
from smcbench.evaluation.instance import Instance  # noqa: E402
from smcbench.evaluation.scoring import score  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

from wall_measure import OUT, SETTINGS  # noqa: E402


def tangent_labels(theta: np.ndarray, s: np.ndarray, k: int, seed: int, n_sub: int = 40_000,
                   h: float = 0.006, radius: float = 0.03, tol: float = 0.004,
                   slope_tol: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """(subsample index, labels) of the tangent-consistent graph's spectral partition."""
    rng = np.random.default_rng([seed, 0x7A9])
    sub = np.sort(rng.choice(len(theta), min(n_sub, len(theta)), replace=False))
    x, y = theta[sub], s[sub]
    pts = np.column_stack([x, y])
    tree = cKDTree(pts)
    # local slope: least squares on neighbours within h (in both coordinates)
    nb = tree.query_ball_point(pts, h)
    lens = np.array([len(n) for n in nb])
    flat = np.concatenate(nb)
    row = np.repeat(np.arange(len(x)), lens)
    dx, dy = x[flat] - x[row], y[flat] - y[row]
    sxx = np.bincount(row, dx * dx, len(x))
    sxy = np.bincount(row, dx * dy, len(x))
    slope = sxy / np.maximum(sxx, 1e-12)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[j] - x[i]
    ok = (np.abs(y[j] - (y[i] + slope[i] * d)) < tol) & (np.abs(y[i] - (y[j] - slope[j] * d)) < tol) \
        & (np.abs(slope[i] - slope[j]) < slope_tol)
    i, j = i[ok], j[ok]
    w = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(len(x), len(x))).tocsr()
    w = (w + w.T).tocsr()
    w = w + sp.identity(len(x), format="csr") * 1e-6
    return sub, partition.spectral_partition(w, k, seed)


def run(setting: str, seed: int) -> dict:
    name, over = SETTINGS[setting]
    inst = Instance(in_memory(resolve(name, over), seed))
    train, test = inst.train, inst.test
    k = inst.world.n_contingencies
    t0 = time.time()
    th, s = train.motor[:, 0], train.sensor[:, 0]
    sub, lab = tangent_labels(th, s, k, seed)
    ref = np.column_stack([th[sub], s[sub]])
    out = {"labels_train": shortcuts.nearest_label(ref, lab, np.column_stack([th, s])),
           "labels_test": shortcuts.nearest_label(ref, lab, np.column_stack([test.motor[:, 0],
                                                                               test.sensor[:, 0]]))}
    m = score(inst, out, "heldout")
    row = {"ari": metrics.ari(inst.test_truth.steps["wall"], out["labels_test"]),
           "bits": m["bits_gained"], "seconds": round(time.time() - t0, 1)}
    print(setting, seed, row, flush=True)
    return row


if __name__ == "__main__":
    setting = sys.argv[1]
    for sd in sys.argv[2:]:
        row = run(setting, int(sd))
        path = OUT / f"{setting}_s{sd}.json"
        if path.exists():
            res = json.loads(path.read_text())
            res["rows"]["@shortcut-static-tangent"] = row
            path.write_text(json.dumps(res, indent=1))
