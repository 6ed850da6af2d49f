"""Proposed metrics: class-balanced objects scores, and the wall query-leak measure."""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from smcbench import metrics


def balanced_matched_accuracy(truth: np.ndarray, labels: np.ndarray) -> float:
    """Mean per-class recall under the best one-to-one matching of labels to classes.

    Every true class (background and each object) weighs the same whatever its number of
    steps; a label matched to no class counts as wrong.  Chance-corrected:
    ``(acc - 1/C) / (1 - 1/C)`` with C classes, so a one-label answer scores 0.
    """
    cls, t = np.unique(truth, return_inverse=True)
    lab, l_ = np.unique(labels, return_inverse=True)
    table = np.zeros((len(cls), len(lab)))
    np.add.at(table, (t, l_), 1.0)
    recall = table / table.sum(axis=1, keepdims=True)
    r, c = linear_sum_assignment(-recall)
    acc = recall[r, c].sum() / len(cls)
    return float((acc - 1 / len(cls)) / (1 - 1 / len(cls)))


def objects_scores(patch: np.ndarray, labels: np.ndarray) -> dict[str, float]:
    """Scores on the scored objects steps (patch >= 0): ARI on object steps, balanced accuracy."""
    ok = patch >= 0
    p, l_ = patch[ok], labels[ok]
    obj = p >= 1
    bal = balanced_matched_accuracy(p, l_)
    return {"ari_object_steps": metrics.ari(p[obj], l_[obj]), "balanced_accuracy": bal,
            "balanced_headline": float((metrics.ari(p[obj], l_[obj]) + bal) / 2)}


def query_leak(inst) -> dict[str, float]:
    """Share of queries whose answer sits in the test observations (wall: same wall segment).

    Wall: some other test step of the same episode and the same uninterrupted wall segment
    (truth) read within 0.01 rad of the target angle, in the answer's outcome bin.
    Objects / retina: measured by the lookup shortcut (its hit rate), not here.
    """
    if inst.world.name != "wall":
        return {}
    test, q = inst.test, inst.queries
    wall = inst.test_truth.steps["wall"]
    ans = inst.answers
    seg = np.cumsum(np.r_[True, (wall[1:] != wall[:-1]) | (test.episode[1:] != test.episode[:-1])])
    motor, sensor = test.motor[:, 0], test.sensor[:, 0]
    edges = np.asarray(q.alphabet["outcome_edges"])
    n_out = q.n_outcomes
    ob = np.clip(np.searchsorted(edges, sensor, side="right") - 1, 0, n_out - 1)
    ob = np.where(sensor >= edges[-1], n_out - 1, ob)
    # sort test steps by (segment, motor); for each query search the target in its segment
    order = np.lexsort((motor, seg))
    key_seg, key_m = seg[order], motor[order]
    qs, qt = seg[q.step], q.target[:, 0]
    lo = np.searchsorted(key_seg * 10.0 + (key_m + 1), qs * 10.0 + (qt + 1 - 0.01))
    hi = np.searchsorted(key_seg * 10.0 + (key_m + 1), qs * 10.0 + (qt + 1 + 0.01))
    any_near = hi > lo
    # is the answer's bin among the near readings? (check the nearest one on each side)
    mid = np.clip(lo, 0, len(order) - 1)
    right = any_near & (ob[order][mid] == ans)
    return {"leak_near_reading": float(any_near.mean()), "leak_same_bin": float(right.mean())}
