"""Exploration on relief seed 0: lag-L partition and sticky HMM for (lags, K, EM iterations) variants.

Usage: python hmm_explore.py [OVERRIDES]   (prints one line per variant; the K = 430 vs 1000
comparison of README.md).  OVERRIDES: a Python dict literal of wall parameters, e.g.
``"{'noise_sd': 0.003}"``.
"""
from __future__ import annotations

import ast
import sys
import time

import reliefwall
import temporal

reliefwall.install()
from smcbench import metrics  # noqa: E402
from smcbench.dataset import in_memory  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

#: (lags, K k-means states, EM iterations) of each variant
VARIANTS = [((20,), 430, 50), (tuple(range(1, 21)), 430, 15), ((20,), 1000, 15),
            ((5, 10, 20, 40), 430, 30)]


def explore(over: dict, variants=VARIANTS) -> None:
    """Print the lag-partition and sticky-HMM test ARI of every variant (seed 0, k = 15)."""
    ds = in_memory(resolve("wall", over), 0)
    tr, te = ds.observations("train"), ds.observations("test")
    y = ds.truth("test").steps["wall"]
    for lags, K, it in variants:
        t = time.time()
        lag = temporal.lag_partition(tr, te, 15, 0, lags=lags, n_states=K)
        a = metrics.ari(y, lag["labels_test"])
        h = temporal.sticky_hmm(tr, te, 15, 0, init=lag, n_states=K, n_iter=it)
        print(lags[:4], K, it, "lag", round(a, 3), "hmm", round(metrics.ari(y, h["labels_test"]), 3),
              h["stay"], round(time.time() - t), flush=True)


if __name__ == "__main__":
    explore(ast.literal_eval(sys.argv[1]) if len(sys.argv) > 1 else {})
