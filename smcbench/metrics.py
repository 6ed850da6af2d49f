"""Scores: contingency recovery (ARI, AMI, class-balanced recovery), log-likelihood,
visual-field and pixel maps, predictability.

Pure functions of arrays.  Which steps are scored, and against which label, is decided by the
evaluator; here only the arithmetic lives.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from sklearn.metrics import adjusted_mutual_info_score, adjusted_rand_score

#: AMI's expected-MI term costs O(n * k_true * k_pred); beyond this many label pairs it is skipped
AMI_MAX_LABEL_PAIRS = 2_000_000


def ari(truth: np.ndarray, labels: np.ndarray) -> float:
    """Adjusted Rand index: 1 for the truth's partition, ~0 for chance, any label names."""
    return float(adjusted_rand_score(truth, labels))


def ami(truth: np.ndarray, labels: np.ndarray) -> float | None:
    """Adjusted mutual information, or None when the partitions are too fine to compute it."""
    k_true, k_pred = np.unique(truth).size, np.unique(labels).size
    if k_true * k_pred > AMI_MAX_LABEL_PAIRS:
        return None
    return float(adjusted_mutual_info_score(truth, labels))


def balanced_accuracy(truth: np.ndarray, labels: np.ndarray) -> float | None:
    """Chance-corrected mean per-class recall under the best one-to-one matching of labels to
    classes (Hungarian); None with fewer than two classes.

    Every true class weighs the same whatever its number of steps, so a large class cannot
    carry the score; a label can stand for one class only, so merging classes costs the recall
    of all but one of them.  Rescaled as ``(acc - 1/C) / (1 - 1/C)``: 1 for the truth (any
    label names), 0 for a single label, about 0 for random labels (below 0 when over-split).
    """
    truth, labels = np.asarray(truth).ravel(), np.asarray(labels).ravel()
    if truth.shape != labels.shape:
        raise ValueError(f"truth and labels differ in length ({truth.size} != {labels.size})")
    classes, t = np.unique(truth, return_inverse=True)
    n_cls = len(classes)
    if n_cls < 2:
        return None
    _, lab = np.unique(labels, return_inverse=True)
    # the non-empty cells of the (class, label) contingency table, each with its recall
    cell, count = np.unique(t.astype(np.int64) * (int(lab.max()) + 1) + lab, return_counts=True)
    c_of, l_of = cell // (int(lab.max()) + 1), cell % (int(lab.max()) + 1)
    recall = count / np.bincount(t, minlength=n_cls)[c_of]
    # an optimal matching uses, per class, only its n_cls best labels (any other can be swapped
    # for one of them left free): the assignment runs on at most n_cls**2 columns
    order = np.lexsort((-recall, c_of))
    c_of, l_of, recall = c_of[order], l_of[order], recall[order]
    first = np.searchsorted(c_of, c_of)
    keep = np.arange(len(c_of)) - first < n_cls
    cols, col = np.unique(l_of[keep], return_inverse=True)
    table = np.zeros((n_cls, len(cols)))
    table[c_of[keep], col] = recall[keep]
    r, c = linear_sum_assignment(table, maximize=True)
    acc = table[r, c].sum() / n_cls
    return float((acc - 1.0 / n_cls) / (1.0 - 1.0 / n_cls))


def balanced_recovery(truth: np.ndarray, labels: np.ndarray,
                      background: int) -> dict[str, float | None]:
    """Recovery with every contingency weighed equally, where one class (``background``) is
    most of the steps: ``balanced_recovery`` is the mean of

    * ``ari_objects`` — ARI on the steps whose truth is not ``background`` (can the method tell
      the other contingencies apart?), and
    * ``balanced_accuracy`` — the chance-corrected matched per-class recall on all steps, the
      background one class among the others (:func:`balanced_accuracy`).

    A labelling that only separates the background from the rest scores 0 on the first and
    1/(C-1) on the second.  With fewer than two non-background classes the first part is
    undefined (None) and the headline is the balanced accuracy alone.
    """
    truth, labels = np.asarray(truth).ravel(), np.asarray(labels).ravel()
    bal = balanced_accuracy(truth, labels)
    fg = truth != background
    ari_fg = ari(truth[fg], labels[fg]) if np.unique(truth[fg]).size >= 2 else None
    parts = [v for v in (ari_fg, bal) if v is not None]
    return {"ari_objects": ari_fg, "balanced_accuracy": bal,
            "balanced_recovery": float(np.mean(parts)) if parts else None}


def mean_log_likelihood(log_proba_of_outcome: np.ndarray) -> float:
    """Mean log-probability (nats per query) of the outcomes that happened."""
    return float(np.mean(log_proba_of_outcome))


def bits_gained(ll: float, ll_marginal: float) -> float:
    """Bits per query gained over the marginal predictor."""
    return float((ll - ll_marginal) / np.log(2.0))


def map_accuracy(predicted: np.ndarray, truth: np.ndarray) -> float:
    """Fraction of (saccade, field) entries whose source field (or -1) is right."""
    return float(np.mean(np.asarray(predicted) == np.asarray(truth)))


def pixel_map_score(predicted: np.ndarray, truth: np.ndarray) -> float:
    """Chance-corrected share of (saccade, pixel) entries whose source pixel (or -1) is right.

    ``(acc - acc0) / (1 - acc0)`` with ``acc`` the share of entries right and ``acc0`` the share
    the all -1 map gets (a map that says nothing): that map scores 0, the truth 1, a map right
    on half the sourced entries and -1 elsewhere 0.5.  Equivalently: (sources right - sources
    claimed where the truth has none) / entries with a source, so a wrong claim where there is
    no source costs a point and a wrong source where there is one costs as much as abstaining.
    """
    predicted, truth = np.asarray(predicted), np.asarray(truth)
    if predicted.shape != truth.shape:
        raise ValueError(f"pixel map of shape {predicted.shape}, expected {truth.shape}")
    n_sourced = int((truth >= 0).sum())
    if n_sourced == 0:
        raise ValueError("the true pixel map has no sourced entry: the score is undefined")
    right = int(((predicted == truth) & (truth >= 0)).sum())
    false_claims = int(((predicted >= 0) & (truth < 0)).sum())
    return float((right - false_claims) / n_sourced)


def expand_field_map(field_map: np.ndarray, fields: np.ndarray, n_pixels: int) -> np.ndarray:
    """A visual-field map (Q, F) as a pixel map (Q, n_pixels): the j-th pixel of field b takes
    the j-th pixel of its source field a as its source (-1 where the field has none)."""
    field_map, fields = np.asarray(field_map, np.int64), np.asarray(fields, np.int64)
    out = np.full((len(field_map), n_pixels), -1, np.int64)
    src = np.where(field_map[..., None] >= 0, fields[np.maximum(field_map, 0)], -1)   # (Q, F, m)
    out[:, fields] = src
    return out


def mutual_information_bits(a: np.ndarray, b: np.ndarray, k: int) -> float:
    """Miller-Madow bias-corrected mutual information (bits) between two code sequences.

    The plug-in estimate is biased upwards with little data; the correction subtracts
    (k_a - 1)(k_b - 1) / 2N nats, with k the number of codes seen.
    """
    n = len(a)
    if n == 0:
        return 0.0
    joint = np.bincount(a * k + b, minlength=k * k).reshape(k, k) / n
    pa, pb = joint.sum(1), joint.sum(0)
    nz = joint > 0
    mi = float(np.sum(joint[nz] * np.log(joint[nz] / np.outer(pa, pb)[nz])))
    ka, kb, kab = (pa > 0).sum(), (pb > 0).sum(), nz.sum()
    mi -= (kab - ka - kb + 1) / (2.0 * n)
    return max(mi, 0.0) / np.log(2.0)
