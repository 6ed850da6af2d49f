"""Scoring: which test steps count, the metrics of one run, and the reference rows.

Pure functions of a dataset instance (truth included) and a method's validated outputs; see
:mod:`smcbench.evaluate` for what is scored and why.  This module, with the toolkit and the
metrics, is part of every record's code hash: changing it invalidates stored results.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from . import metrics
from .dataset import Dataset
from .methods import MethodError
from .predictor import implied_log_proba, retina_log_proba

REFERENCES = ("@truth", "@oracle", "@chance", "@marginal")


def _fill(ds: Dataset, cache: dict) -> None:
    """Read the observable inputs of an instance once per instance."""
    if "train_obs" not in cache:
        cache["train_obs"], cache["test_obs"] = ds.observations("train"), ds.observations("test")
        cache["queries"] = ds.queries()


def _camera_order(ds: Dataset, cache: dict) -> tuple[Any, Any]:
    """Train and test observations with each field's pixels in the camera's own order.

    The prediction outcomes are codes of the world's field contents; a naive agent that reads
    its pixels permuted (retina ``permute_fields``) is scored on the same outcomes, so the
    evaluator's implied predictor and leftover-predictability measure read the fields in camera
    order (from the hidden permutation).  The method itself only ever sees its own order.
    """
    if "train_camera" not in cache:
        world = ds.world
        train, test = cache["train_obs"], cache["test_obs"]
        if getattr(world, "permute_fields", False):
            from .observations import Observations
            perm = ds.truth("train").setup["field_permutation"]
            train, test = (Observations(o.t, o.episode, o.motor, o.command,
                                        world.unpermute(o.sensor, perm), o.description)
                           for o in (train, test))
        cache["train_camera"], cache["test_camera"] = train, test
    return cache["train_camera"], cache["test_camera"]


# -- scoring -----------------------------------------------------------------------------------
def scored_steps(ds: Dataset) -> tuple[np.ndarray | None, np.ndarray | None, int]:
    """(mask of scored test steps, their truth labels, number excluded) for ARI."""
    truth = ds.truth("test").steps
    if ds.world.name == "wall":
        lab = truth["wall"]
        return np.ones(len(lab), bool), lab, 0
    if ds.world.name == "objects":
        lab = truth["patch"]
        mask = lab >= 0
        return mask, lab[mask], int((~mask).sum())
    return None, None, 0


def score(ds: Dataset, outputs: dict[str, Any], alpha: float | str, cache: dict) -> dict[str, Any]:
    """All metrics of one run's validated outputs.

    ``alpha`` smooths the implied predictors: a number, or ``"heldout"`` to choose it per model
    (the method's and the marginal's, each on held-out train samples), reported as ``alpha``
    and ``marginal_alpha``.
    """
    world = ds.world
    _fill(ds, cache)
    if "answers" not in cache:
        cache["answers"] = ds.answers()
        cache["scored"] = scored_steps(ds)
    train_obs, test_obs, queries, answers = (cache[k] for k in ("train_obs", "test_obs",
                                                                 "queries", "answers"))
    mask, truth, excluded = cache["scored"]
    m: dict[str, Any] = {"n_queries": int(len(queries)),
                         "n_labels": int(np.unique(outputs["labels_test"]).size)}
    if mask is not None:
        lab = outputs["labels_test"][mask]
        m.update(ari=metrics.ari(truth, lab), ami=metrics.ami(truth, lab),
                 n_scored=int(mask.sum()), n_excluded=excluded)
    else:
        m.update(ari=None, ami=None, n_scored=0, n_excluded=0)
    # prediction
    if world.name == "retina":
        train_obs, test_obs = _camera_order(ds, cache)
        shape = (len(world.commands), world.n_fields)
        if "marginal_ll" not in cache:
            info: dict = {}
            cache["marginal_ll"] = metrics.mean_log_likelihood(retina_log_proba(
                world, train_obs, test_obs, np.full(shape, -1), queries, answers, alpha, info))
            cache["marginal_alpha"] = info["alpha"]
        vf = outputs.get("visual_field_map")
        true_map = world.visual_field_map()
        if vf is not None:
            m["visual_field_accuracy"] = metrics.map_accuracy(vf, true_map)
        else:
            m["visual_field_accuracy"] = None
        m["env_predictability_bits"] = environment_predictability(
            world, test_obs, queries.alphabet["codebook"], vf if vf is not None else true_map)
        if "log_proba" in outputs:
            lp = outputs["log_proba"][np.arange(len(queries)), answers]
            m["predictor"] = "method"
        else:
            info = {}
            lp = retina_log_proba(world, train_obs, test_obs,
                                  vf if vf is not None else np.full(shape, -1), queries, answers,
                                  alpha, info)
            m["predictor"] = "implied by the visual-field map"
            m["alpha"] = info["alpha"]
    else:
        if "marginal_ll" not in cache:
            zeros = np.zeros(len(train_obs), np.int64)
            info = {}
            cache["marginal_ll"] = metrics.mean_log_likelihood(implied_log_proba(
                world, train_obs, zeros, np.zeros(len(test_obs), np.int64), queries, answers, alpha,
                info))
            cache["marginal_alpha"] = info["alpha"]
        if "log_proba" in outputs:
            lp = outputs["log_proba"][np.arange(len(queries)), answers]
            m["predictor"] = "method"
        else:
            info = {}
            lp = implied_log_proba(world, train_obs, outputs["labels_train"],
                                   outputs["labels_test"], queries, answers, alpha, info)
            m["predictor"] = "implied by the labels"
            m["alpha"] = info["alpha"]
    ll = metrics.mean_log_likelihood(lp)
    m["nll_nats"] = -ll
    m["marginal_nll_nats"] = -cache["marginal_ll"]
    m["marginal_alpha"] = cache["marginal_alpha"]
    m["bits_gained"] = metrics.bits_gained(ll, cache["marginal_ll"])
    return m


def environment_predictability(world, obs, codebook: np.ndarray, vf_map: np.ndarray) -> float:
    """Mean bias-corrected MI (bits) of field pairs (a before, b after) not linked by the map."""
    pix = world.field_pixels()
    codes = world.encode(codebook, obs.sensor[:, pix].reshape(len(obs), len(pix), -1))
    i, j = obs.transitions()
    match = np.all(obs.command[j][:, None, :] == world.commands[None], axis=2)
    sacc = match.argmax(axis=1)
    k = len(codebook)
    values = []
    for q in range(len(world.commands)):       # 8 x 16 pairs: a small fixed loop
        sel = sacc == q
        for a in range(world.n_fields):
            for b in range(world.n_fields):
                if vf_map[q, b] == a:
                    continue
                values.append(metrics.mutual_information_bits(codes[i[sel], a], codes[j[sel], b], k))
    return float(np.mean(values)) if values else 0.0


def reference_outputs(name: str, ds: Dataset, seed: int) -> dict[str, Any]:
    """Outputs of the evaluator's own reference rows: the truth, chance, the marginal."""
    world = ds.world
    n_train, n_test = len(ds.observations("train").t), len(ds.observations("test").t)
    shape = (len(getattr(world, "commands", [])), getattr(world, "n_fields", 0))
    label = world.truth_label
    if name == "@truth":
        out = {"labels_train": ds.truth("train").steps[label] if label else np.zeros(n_train, np.int64),
               "labels_test": ds.truth("test").steps[label] if label else np.zeros(n_test, np.int64)}
        if world.name == "retina":
            out["visual_field_map"] = world.visual_field_map()
    elif name == "@oracle":
        out = oracle_outputs(ds, seed)
    elif name == "@chance":
        rng = np.random.default_rng([seed, 0xC4A2CE])
        k = world.n_contingencies
        out = {"labels_train": rng.integers(0, k, n_train), "labels_test": rng.integers(0, k, n_test)}
        if world.name == "retina":
            out["visual_field_map"] = rng.integers(-1, world.n_fields, shape)
    elif name == "@marginal":
        out = {"labels_train": np.zeros(n_train, np.int64), "labels_test": np.zeros(n_test, np.int64)}
        if world.name == "retina":
            out["visual_field_map"] = np.full(shape, -1, np.int64)
    else:
        raise MethodError(f"unknown reference {name!r} (known: {', '.join(REFERENCES)})")
    out["labels_train"] = np.asarray(out["labels_train"], np.int64)
    out["labels_test"] = np.asarray(out["labels_test"], np.int64)
    return out


def oracle_outputs(ds: Dataset, seed: int) -> dict[str, Any]:
    """The best partition of the baselines' own discretisation, chosen with the truth.

    Each state (wall: k-means cell of (sensor, motor), K = 430, as the paper's; objects: a patch
    seen anywhere in the train split, matched exactly or, with a noisy sensor, to the nearest
    train reading within the world's ``outcome_tolerance``) takes the majority truth label of its
    train steps; a reading that matches no state is background.  It bounds what a method built on
    that discretisation can reach, and so shows how much room a dataset leaves.
    """
    from threadpoolctl import threadpool_limits

    from . import graph
    world = ds.world
    train, test = ds.observations("train"), ds.observations("test")
    t_train = ds.truth("train").steps
    if world.name == "retina":
        return {"labels_train": np.zeros(len(train), np.int64),
                "labels_test": np.zeros(len(test), np.int64),
                "visual_field_map": world.visual_field_map()}
    with threadpool_limits(1):
        if world.name == "wall":
            model = graph.KMeansStates(430, seed=seed).fit(graph.sensorimotor_features(train))
            s_train = model.states_
            s_test = model.transform(graph.sensorimotor_features(test))
            label, n_states = t_train["wall"], 430
        else:
            ref = train.sensor
            s_train, s_test = (_nearest_state(ref, o.sensor, world.outcome_tolerance) for o in (train, test))
            label, n_states = t_train["patch"], len(ref)
    ok = (s_train >= 0) & (label >= 0)
    k = int(label.max()) + 1
    votes = np.bincount(s_train[ok] * k + label[ok], minlength=n_states * k).reshape(n_states, k)
    best = votes.argmax(axis=1)
    return {"labels_train": np.where(s_train >= 0, best[np.maximum(s_train, 0)], 0).astype(np.int64),
            "labels_test": np.where(s_test >= 0, best[np.maximum(s_test, 0)], 0).astype(np.int64)}


def _nearest_state(reference: np.ndarray, sensor: np.ndarray, tolerance: float) -> np.ndarray:
    """Index of the matching reference patch (exact, or nearest within ``tolerance``), else -1."""
    if tolerance <= 0:
        from .graph import PatchStates
        ps = PatchStates().fit(reference)
        # PatchStates sorts its vocabulary; map back to reference rows
        return ps.transform(sensor)
    from scipy.spatial import cKDTree
    dist, idx = cKDTree(reference.astype(np.float64)).query(sensor.astype(np.float64),
                                                            distance_upper_bound=tolerance)
    return np.where(np.isfinite(dist), idx, -1).astype(np.int64)

