"""The evaluator's own reference rows: outputs computed here, scored like a method's.

* ``@truth`` — the hidden truth in the output format;
* ``@state-majority`` — the best labelling of the baselines' discretisation by majority vote
  with the truth (each discrete state takes the majority truth label of its train steps): what
  labelling those states one by one can reach; not a bound (a method using time or context
  can beat it);
* ``@chance`` — uniformly random labels (and map) of the known number of contingencies;
* ``@marginal`` — outputs that say nothing (one contingency), the prediction baseline;
* ``@shortcut-*`` — the shortcut suite (:mod:`smcbench.shortcuts`): methods that by
  construction cannot discover contingencies, given exactly what a method is given;
* ``@bound-single-reading`` — each step's Bayes-optimal label from its own reading alone
  (:meth:`smcbench.worlds.base.World.single_reading_bound`; where a world has none, the truth).

Each world says what these are in its own terms (:class:`smcbench.worlds.base.World`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..methods import MethodError
from ..shortcuts import SHORTCUTS, Given, shortcut_outputs
from .instance import Instance

#: the single-reading bound row
BOUND_SINGLE_READING = "@bound-single-reading"
REFERENCES = ("@truth", "@state-majority", "@chance", "@marginal", *SHORTCUTS,
              BOUND_SINGLE_READING)
#: reference rows that were renamed, and their current names
RENAMED = {"@oracle": "@state-majority"}
#: the @chance row's stream, spawned from the evaluation seed
CHANCE_STREAM = 0xC4A2CE


def check_reference_name(name: str) -> None:
    """Refuse a reference row's former name with a one-line :class:`MethodError` naming the row
    that replaced it (``@oracle`` was not an upper bound, so it is no longer called one)."""
    if name in RENAMED:
        raise MethodError(f"reference {name!r} is now {RENAMED[name]!r} (the baselines' "
                          f"discretisation labelled by majority vote with the truth; not a bound)")


def reference_outputs(name: str, inst: Instance, seed: int,
                      track: str = "known-k") -> dict[str, Any]:
    """Outputs of reference row ``name`` on an instance (truth read here: score them next).

    A shortcut reads only what a method's job holds on ``track`` (the number of contingencies
    on the known-k track alone); the other rows may read truth.
    """
    world = inst.world
    n_train, n_test = len(inst.train), len(inst.test)
    if name in SHORTCUTS:
        k = world.n_contingencies if track == "known-k" else None
        given = Given(inst.train, inst.test, inst.queries, inst.train.description, k, seed)
        from threadpoolctl import threadpool_limits
        with threadpool_limits(1):
            out = shortcut_outputs(name, given, world.structure_free_outputs(n_train, n_test))
    elif name == BOUND_SINGLE_READING:
        out = single_reading_outputs(inst)
    elif name == "@truth":
        out = world.truth_outputs(inst.train_truth.steps, inst.test_truth.steps, n_train, n_test)
    elif name == "@state-majority":
        from threadpoolctl import threadpool_limits
        with threadpool_limits(1):
            out = world.state_majority_outputs(inst.train, inst.test, inst.train_truth.steps, seed)
    elif name == "@chance":
        out = world.chance_outputs(np.random.default_rng([seed, CHANCE_STREAM]), n_train, n_test)
    elif name == "@marginal":
        out = world.structure_free_outputs(n_train, n_test)
    else:
        check_reference_name(name)
        raise MethodError(f"unknown reference {name!r} (known: {', '.join(REFERENCES)})")
    out = dict(out)
    out["labels_train"] = np.asarray(out["labels_train"], np.int64)
    out["labels_test"] = np.asarray(out["labels_test"], np.int64)
    return out


def single_reading_outputs(inst: Instance) -> dict[str, Any]:
    """The ``@bound-single-reading`` row: each split labelled by the world's single-reading
    bound; a world without one (no per-step truth) gets the truth's outputs."""
    world = inst.world
    setup = inst.train_truth.setup
    labels = {split: world.single_reading_bound(setup, obs, truth.steps)
              for split, obs, truth in (("train", inst.train, inst.train_truth),
                                        ("test", inst.test, inst.test_truth))}
    if labels["train"] is None or labels["test"] is None:
        return world.truth_outputs(inst.train_truth.steps, inst.test_truth.steps,
                                   len(inst.train), len(inst.test))
    out = dict(world.structure_free_outputs(len(inst.train), len(inst.test)))
    out.update(labels_train=labels["train"], labels_test=labels["test"])
    return out
