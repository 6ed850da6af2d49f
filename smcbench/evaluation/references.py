"""The evaluator's own reference rows: outputs computed here, scored like a method's.

* ``@truth`` — the hidden truth in the output format;
* ``@oracle`` — the best partition of the baselines' own discretisation, chosen with the truth
  (each discrete state takes the majority truth label of its train steps): it shows how much
  room a dataset leaves to a method built on that discretisation;
* ``@chance`` — uniformly random labels (and map) of the known number of contingencies;
* ``@marginal`` — outputs that say nothing (one contingency), the prediction baseline;
* ``@simulator`` — the world's own predictive distribution of each query's outcome given the
  hidden state (:meth:`World.simulator_log_proba`): the entropy floor of the prediction task,
  so ``@marginal`` and ``@simulator`` bound every method's bits gained.

Each world says what these are in its own terms (:class:`smcbench.worlds.base.World`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..methods import MethodError
from .instance import Instance

REFERENCES = ("@truth", "@oracle", "@chance", "@marginal", "@simulator")
#: the @chance row's stream, spawned from the evaluation seed
CHANCE_STREAM = 0xC4A2CE


def reference_outputs(name: str, inst: Instance, seed: int) -> dict[str, Any]:
    """Outputs of reference row ``name`` on an instance (truth read here: score them next)."""
    world = inst.world
    n_train, n_test = len(inst.train), len(inst.test)
    if name == "@truth":
        out = world.truth_outputs(inst.train_truth.steps, inst.test_truth.steps, n_train, n_test)
    elif name == "@oracle":
        from threadpoolctl import threadpool_limits
        with threadpool_limits(1):
            out = world.oracle_outputs(inst.train, inst.test, inst.train_truth.steps, seed)
    elif name == "@chance":
        out = world.chance_outputs(np.random.default_rng([seed, CHANCE_STREAM]), n_train, n_test)
    elif name == "@marginal":
        out = world.structure_free_outputs(n_train, n_test)
    elif name == "@simulator":
        lp = world.simulator_log_proba(inst.test_truth.setup, inst.queries, inst.view[1],
                                       inst.test_truth)
        if lp is None:
            raise MethodError(f"world {world.name!r} gives no simulator predictive distribution")
        out = dict(world.structure_free_outputs(n_train, n_test), log_proba=np.asarray(lp),
                   predictor="the world's simulator")
    else:
        raise MethodError(f"unknown reference {name!r} (known: {', '.join(REFERENCES)})")
    out = dict(out)
    out["labels_train"] = np.asarray(out["labels_train"], np.int64)
    out["labels_test"] = np.asarray(out["labels_test"], np.int64)
    return out
