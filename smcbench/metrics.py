"""Scores: contingency recovery (ARI, AMI), log-likelihood, visual-field map, predictability.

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
