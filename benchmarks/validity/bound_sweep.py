"""Single-reading bound (test ARI) of the relief wall against sensor noise and relief strength.

Usage: python bound_sweep.py  -> results/bound_sweep.json; seeds 0-2, test split only.
"""
import json
import sys

sys.path[:0] = ["/work/research13", "/work/research13/snapshot"]
import reliefwall  # noqa: E402

reliefwall.install()
from smcbench import metrics  # noqa: E402
from smcbench.dataset import in_memory  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

rows = []
for relief_sd in (0.15, 0.25):
    for noise in (0.0, 0.001, 0.002, 0.005, 0.01):
        for seed in (0, 1, 2):
            over = {"relief_sd": relief_sd, "noise_sd": noise, "train_steps": 20000}
            ds = in_memory(resolve("wall", over), seed)
            te = ds.observations("test")
            b = reliefwall.bayes_single_reading(ds.world, ds.truth("test").setup, te.motor, te.sensor)
            r = {"relief_sd": relief_sd, "noise_sd": noise, "seed": seed,
                 "bound_ari": metrics.ari(ds.truth("test").steps["wall"], b)}
            print(r, flush=True)
            rows.append(r)
json.dump(rows, open("/work/research13/results/bound_sweep.json", "w"), indent=1)
