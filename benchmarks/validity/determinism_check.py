"""Each shortcut twice on small instances: identical outputs (prints one line per shortcut).

Usage: python determinism_check.py  -> results/determinism.json
"""
import json
import sys

sys.path[:0] = ["/work/research13", "/work/research13/snapshot"]
import numpy as np  # noqa: E402

import shortcuts  # noqa: E402
from smcbench.dataset import in_memory  # noqa: E402
from smcbench.evaluation.outputs import Expected, check_outputs  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

res = {}
for name, over in (("wall", {"train_steps": 20000, "test_steps": 20000, "n_queries": 2000}),
                   ("objects", {"train_scenes": 20, "test_scenes": 10, "n_queries": 1000}),
                   ("retina", {"train_scenes": 30, "test_scenes": 10, "n_queries": 1000})):
    ds = in_memory(resolve(name, over), 0)
    tr, te, q = ds.observations("train"), ds.observations("test"), ds.queries()
    shape = (len(ds.world.commands), ds.world.n_fields) if name == "retina" else None
    exp = Expected(len(tr), len(te), len(q), q.n_outcomes, shape)
    for row, fn in shortcuts.SHORTCUTS.items():
        a = fn(tr, te, q, tr.description, ds.world.n_contingencies, 3)
        b = fn(tr, te, q, tr.description, ds.world.n_contingencies, 3)
        check_outputs(a, exp)                       # the evaluator's own format checks
        same = all(np.array_equal(a[k], b[k]) for k in a if k != "summary") and a.keys() == b.keys()
        res[f"{name} {row}"] = bool(same)
        print(name, row, "deterministic" if same else "DIFFERS", flush=True)
json.dump(res, open("/work/research13/results/determinism.json", "w"), indent=1)
