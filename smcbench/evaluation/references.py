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
* ``@shortcut-static-best`` — the best of the static candidates on the test truth
  (:func:`static_best_outputs`): an upper envelope of the single-reading clusterings, not a
  method (choosing by the test truth is the evaluator's privilege), so that certification
  measures the strongest shortcut a sceptic could build, not the one stability happens to pick;
* ``@bound-single-reading`` — each step's Bayes-optimal label from its own reading alone
  (:meth:`smcbench.worlds.base.World.single_reading_bound`; where a world has none, the truth).
* ``@simulator`` — the world's own predictive distribution of each query's outcome given the
  hidden state (:meth:`World.simulator_log_proba`): the entropy floor of the prediction task,
  so ``@marginal`` and ``@simulator`` bound every method's bits gained.

Each world says what these are in its own terms (:class:`smcbench.worlds.base.World`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..methods import MethodError
from ..shortcuts import POOLED, SHORTCUTS, CandidatePool, Given, shortcut_outputs
from .instance import Instance

#: the single-reading bound row
BOUND_SINGLE_READING = "@bound-single-reading"
#: the envelope of the static candidates (chosen on the test truth)
STATIC_BEST = "@shortcut-static-best"
REFERENCES = ("@truth", "@state-majority", "@chance", "@marginal", "@simulator",
              *SHORTCUTS, STATIC_BEST, BOUND_SINGLE_READING)
#: reference rows that were renamed, and their current names
RENAMED = {"@oracle": "@state-majority"}
#: the @chance row's stream, spawned from the evaluation seed
CHANCE_STREAM = 0xC4A2CE


def check_reference_name(name: str) -> None:
    """Refuse a reference row's former name with a one-line :class:`MethodError` naming the row
    that replaced it (``@oracle`` was not an upper bound, so it is no longer called one), and an
    unknown ``@`` name with the list of the rows there are."""
    if name in RENAMED:
        raise MethodError(f"reference {name!r} is now {RENAMED[name]!r} (the baselines' "
                          f"discretisation labelled by majority vote with the truth; not a bound)")
    if name.startswith("@") and name not in REFERENCES:
        raise MethodError(f"unknown reference row {name!r} (known: {', '.join(REFERENCES)})")


def reference_outputs(name: str, inst: Instance, seed: int,
                      track: str = "known-k") -> dict[str, Any]:
    """Outputs of reference row ``name`` on an instance (truth read here: score them next).

    A shortcut reads only what a method's job holds on ``track`` (the number of contingencies
    on the known-k track alone); the other rows may read truth.
    """
    world = inst.world
    n_train, n_test = len(inst.train), len(inst.test)
    why = world.not_applicable().get(name)
    if why is not None:
        raise MethodError(f"reference {name} is not applicable to dataset "
                          f"{inst.dataset.spec.name!r}: {why}")
    if name in SHORTCUTS:
        from threadpoolctl import threadpool_limits
        with threadpool_limits(1):
            given = _given(inst, seed, track)
            out = shortcut_outputs(name, given, world.structure_free_outputs(n_train, n_test),
                                   candidate_pool(inst, given) if name in POOLED else None)
    elif name == STATIC_BEST:
        out = static_best_outputs(inst, seed, track)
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
    elif name == "@simulator":
        lp = world.simulator_log_proba(inst.test_truth.setup, inst.queries, inst.view[1],
                                       inst.test_truth)
        if lp is None:
            raise MethodError(f"world {world.name!r} gives no simulator predictive distribution")
        out = dict(world.structure_free_outputs(n_train, n_test), log_proba=np.asarray(lp),
                   predictor="the world's simulator")
    else:
        check_reference_name(name)
        raise MethodError(f"unknown reference {name!r} (known: {', '.join(REFERENCES)})")
    out = dict(out)
    out["labels_train"] = np.asarray(out["labels_train"], np.int64)
    out["labels_test"] = np.asarray(out["labels_test"], np.int64)
    return out


def _given(inst: Instance, seed: int, track: str) -> Given:
    """What a method's job holds on ``track`` (the number of contingencies on known-k only)."""
    k = inst.world.n_contingencies if track == "known-k" else None
    return Given(inst.train, inst.test, inst.queries, inst.train.description, k, seed)


def candidate_pool(inst: Instance, given: Given) -> CandidatePool:
    """The static candidates fitted on the instance's train readings for ``given``'s k and
    seed, once per instance (:meth:`Instance.observable_once`): ``@shortcut-static``,
    ``@shortcut-sensor`` and ``@shortcut-static-best`` of both tracks fit the same candidates on
    the same readings, so they share the fits (the evaluator's own code on observations only;
    a submitted method never sees the pool)."""
    return inst.observable_once(("static-candidates", int(given.seed), int(given.k)),
                                lambda: CandidatePool(given))


def static_best_outputs(inst: Instance, seed: int, track: str) -> dict[str, Any]:
    """The ``@shortcut-static-best`` row: of the static candidates' labellings (each fitted
    on train without truth, :func:`smcbench.shortcuts.static.candidate_labels`), the one
    that scores highest on the test truth in the headline metric (then ARI, then bits).  Its
    ``summary`` names it, gives every candidate's headline value and the highest bits gained
    of any candidate (``bits_gained.best``), which certification counts as this row's bits."""
    import math

    from threadpoolctl import threadpool_limits

    from ..shortcuts.static import candidate_labels
    from .scoring import score
    world = inst.world
    base = world.structure_free_outputs(len(inst.train), len(inst.test))
    given = _given(inst, seed, track)
    with threadpool_limits(1):
        labels = candidate_labels(given, pool=candidate_pool(inst, given))
    alpha = inst.dataset.spec.evaluation["alpha"]

    def num(v: Any) -> float:
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else -math.inf
    scored: dict[str, tuple[dict[str, Any], tuple[float, float, float]]] = {}
    seen: dict[bytes, str] = {}                      # candidates that label alike score alike
    for cand, lab in labels.items():
        both = np.concatenate([lab["labels_train"], lab["labels_test"]])
        key = np.unique(both, return_inverse=True)[1].astype(np.int64).tobytes()
        if key in seen:
            scored[cand] = scored[seen[key]]
            continue
        seen[key] = cand
        out = dict(base, **lab)
        m = score(inst, out, alpha, with_ami=world.headline == "ami")   # else AMI ranks nothing
        scored[cand] = (out, (num(m.get(world.headline)), num(m.get("ari")),
                              num(m.get("bits_gained"))))
    best = max(scored, key=lambda c: scored[c][1])
    bits = max(scored, key=lambda c: scored[c][1][2])
    summary: dict[str, Any] = {"candidate": best, "chosen_by": "test truth (an envelope)"}
    if math.isfinite(scored[bits][1][2]):
        summary.update({"bits_gained.best": round(scored[bits][1][2], 6),
                        "bits_gained.best_candidate": bits})
    summary.update({f"{world.headline}.{c}": round(v[1][0], 6) for c, v in scored.items()
                    if math.isfinite(v[1][0])})
    return dict(scored[best][0], summary=summary)


def single_reading_outputs(inst: Instance) -> dict[str, Any]:
    """The ``@bound-single-reading`` row: each split labelled by the world's single-reading
    bound; a world without one (no per-step truth) gets the truth's outputs.

    Where a world has no posterior of its own (the default of
    :meth:`smcbench.worlds.base.World.single_reading_bound`), the bound is the majority truth
    label per distinct reading *of the scored split itself*: the best any function of the
    reading can do on that sample, so a valid upper bound; where every reading is distinct
    (a noisy continuous sensor) it is the truth, valid but vacuous.  A majority estimated on
    train truth and applied to test readings would be tighter but no bound (it cannot label
    an unseen reading, and estimation error lets a single-reading method beat it)."""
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
