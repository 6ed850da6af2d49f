"""Each shortcut twice on small instances: identical outputs (prints one line per shortcut).

Usage: python determinism_check.py  -> results/determinism.json ("<dataset> <shortcut>": true if
both calls return identical outputs and those pass the evaluator's ``check_outputs``; a failed
check is printed with the evaluator's message).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np

import shortcuts
from smcbench.dataset import in_memory
from smcbench.evaluation.outputs import Expected, OutputError, check_outputs
from smcbench.spec import resolve

OUT = Path(__file__).resolve().parent / "results" / "determinism.json"
#: the instances checked (seed 0), smaller than the standard ones
SIZES: dict[str, dict[str, Any]] = {
    "wall": {"train_steps": 20000, "test_steps": 20000, "n_queries": 2000},
    "objects": {"train_scenes": 20, "test_scenes": 10, "n_queries": 1000},
    "retina": {"train_scenes": 30, "test_scenes": 10, "n_queries": 1000},
}


def check(sizes: Mapping[str, Mapping[str, Any]] = SIZES) -> dict[str, bool]:
    """"<dataset> <shortcut>" -> whether two calls with one seed return identical outputs that
    pass the evaluator's own format checks."""
    res = {}
    for name, over in sizes.items():
        ds = in_memory(resolve(name, over), 0)
        tr, te, q = ds.observations("train"), ds.observations("test"), ds.queries()
        exp = Expected(len(tr), len(te), len(q), q.n_outcomes, ds.world.map_shape)
        for row, fn in shortcuts.SHORTCUTS.items():
            a = fn(tr, te, q, tr.description, ds.world.n_contingencies, 3)
            b = fn(tr, te, q, tr.description, ds.world.n_contingencies, 3)
            same = all(np.array_equal(a[k], b[k]) for k in a if k != "summary") and a.keys() == b.keys()
            try:
                check_outputs(a, exp)                   # the evaluator's own format checks
                checked = "passes check_outputs"
            except OutputError as exc:
                checked = f"FAILS check_outputs: {exc}"
            res[f"{name} {row}"] = bool(same) and checked.startswith("passes")
            print(name, row, "deterministic" if same else "DIFFERS", checked, flush=True)
    return res


if __name__ == "__main__":
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(check(), indent=1))
