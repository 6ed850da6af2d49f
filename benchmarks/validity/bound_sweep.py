"""Single-reading bound (test ARI) of the relief wall against sensor noise and relief strength.

Usage: python bound_sweep.py  -> results/bound_sweep.json; seeds 0-2, test split only.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import reliefwall

reliefwall.install()
from smcbench import metrics  # noqa: E402
from smcbench.dataset import in_memory  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "bound_sweep.json"


def sweep(extra: Mapping[str, Any] | None = None, seeds=(0, 1, 2)) -> list[dict]:
    """One row per (relief_sd, noise_sd, seed); ``extra``: further overrides (e.g. sizes)."""
    rows = []
    for relief_sd in (0.15, 0.25):
        for noise in (0.0, 0.001, 0.002, 0.005, 0.01):
            for seed in seeds:
                over = {"relief_sd": relief_sd, "noise_sd": noise, "train_steps": 20000,
                        **(extra or {})}
                ds = in_memory(resolve("wall", over), seed)
                te = ds.observations("test")
                b = reliefwall.bayes_single_reading(ds.world, ds.truth("test").setup, te.motor,
                                                    te.sensor)
                r = {"relief_sd": relief_sd, "noise_sd": noise, "seed": seed,
                     "bound_ari": metrics.ari(ds.truth("test").steps["wall"], b)}
                print(r, flush=True)
                rows.append(r)
    return rows


if __name__ == "__main__":
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(sweep(), indent=1))
