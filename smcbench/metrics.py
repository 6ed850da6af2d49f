"""Scores: contingency recovery (ARI, AMI), log-likelihood, visual-field and pixel maps, predictability.

Pure functions of arrays.  Which steps are scored, and against which label, is decided by the
evaluator; here only the arithmetic lives.
"""
from __future__ import annotations

import numpy as np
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
