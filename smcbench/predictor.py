"""The predictor a partition implies: outcome statistics pooled per contingency.

For a method that labels steps but does not answer queries itself, the evaluator estimates, on
the train split, ``P(outcome | contingency, context)`` with add-alpha smoothing, and scores the
test queries with it.  This module is the world-free estimator; each world says, in its
``implied_log_proba``, what a sample's *group*, *context* and *outcome* are, from observations
only:

* wall: context = the motor angle's bin, outcome = the distance reading's bin, so a query
  "what will I read at theta*?" is answered by the readings seen at that angle in the same
  contingency;
* objects: the train samples are the observed small moves (displacements no larger than the
  queries'), grouped by the contingency of the starting step; outcome = the index of the patch
  reached in the query alphabet (or "novel").  A query "what after moving by dM from here?" is
  answered by where small moves from the same contingency led: onto its own patches, or off it;
* retina: the method's visual-field map replaces the partition: the code of field b after
  saccade q is predicted from the code, before it, of the field the map names as its source.

The *marginal predictor* is the same model with a single contingency.
"""
from __future__ import annotations

import numpy as np


def _keys_lookup(train_keys: np.ndarray, query_keys: np.ndarray) -> np.ndarray:
    """Count of each query key among the train keys (sparse: no dense table)."""
    uniq, counts = np.unique(train_keys, return_counts=True)
    pos = np.clip(np.searchsorted(uniq, query_keys), 0, max(len(uniq) - 1, 0))
    hit = (uniq[pos] == query_keys) if len(uniq) else np.zeros(len(query_keys), bool)
    return np.where(hit, counts[pos] if len(uniq) else 0, 0)


def pooled_log_proba(train_group: np.ndarray, train_ctx: np.ndarray, train_outcome: np.ndarray,
                     query_group: np.ndarray, query_ctx: np.ndarray, query_outcome: np.ndarray,
                     n_outcomes: int, alpha: float) -> np.ndarray:
    """log P(query_outcome | group, ctx) with add-alpha smoothing, one value per query.

    Groups and contexts are arbitrary non-negative integers; a group never seen in train gets
    the uniform distribution.  The full distribution over outcomes is normalised by
    construction: (n[g,x,o] + alpha) / (n[g,x] + alpha * n_outcomes).
    """
    n_ctx = int(max(train_ctx.max(initial=0), query_ctx.max(initial=0))) + 1
    _, g_inv = np.unique(np.concatenate([train_group, query_group]), return_inverse=True)
    tg, qg = g_inv[: len(train_group)].astype(np.int64), g_inv[len(train_group):].astype(np.int64)
    gx_train, gx_query = tg * n_ctx + train_ctx, qg * n_ctx + query_ctx
    n_gx = _keys_lookup(gx_train, gx_query)
    n_gxo = _keys_lookup(gx_train * n_outcomes + train_outcome, gx_query * n_outcomes + query_outcome)
    return np.log(n_gxo + alpha) - np.log(n_gx + alpha * n_outcomes)


#: smoothing strengths tried when alpha is chosen on held-out train data (10^-4 .. 10^3, three
#: per decade): wide, because with little data the marginal wants alpha near 10 and beyond
ALPHA_GRID = np.round(np.geomspace(1e-4, 1e3, 22), 6)
#: contiguous folds of the train samples for choosing alpha
ALPHA_FOLDS = 5
HELDOUT = "heldout"


def heldout_alpha(train_group: np.ndarray, train_ctx: np.ndarray, train_outcome: np.ndarray,
                  n_outcomes: int, grid: np.ndarray = ALPHA_GRID, folds: int = ALPHA_FOLDS) -> float:
    """The alpha of :func:`pooled_log_proba` that best predicts held-out train samples.

    The samples (in step order) are cut into ``folds`` contiguous blocks, so that a held-out
    block holds whole stretches of episodes, with environmental states the other blocks may
    never have seen, as the test split does.  Each block is predicted from the counts of the
    others; the grid value with the highest total log-likelihood wins (the smallest on a tie).
    Tuning per model is what keeps a fixed alpha from flattering sparse partitions: with little
    data, one alpha for all makes a random partition (thin counts, flatter predictions) beat
    the marginal on unseen states.
    """
    n = len(train_group)
    grid = np.asarray(grid, dtype=np.float64)
    if n < 2 * folds:
        return float(grid[len(grid) // 2])
    n_ctx = int(train_ctx.max(initial=0)) + 1
    _, g = np.unique(train_group, return_inverse=True)
    gx = g.astype(np.int64).ravel() * n_ctx + train_ctx
    gxo = gx * n_outcomes + train_outcome
    edges = np.linspace(0, n, folds + 1).astype(np.int64)
    total = np.zeros(len(grid))
    for a, b in zip(edges[:-1], edges[1:]):             # a handful of folds, vectorised inside
        rest = np.r_[0:a, b:n]
        n_gx = _keys_lookup(gx[rest], gx[a:b]).astype(np.float64)
        n_gxo = _keys_lookup(gxo[rest], gxo[a:b]).astype(np.float64)
        total += (np.log(n_gxo[None, :] + grid[:, None])
                  - np.log(n_gx[None, :] + grid[:, None] * n_outcomes)).sum(axis=1)
    return float(grid[int(np.argmax(total))])


def choose_alpha(alpha: float | str, t_group: np.ndarray, t_ctx: np.ndarray, t_out: np.ndarray,
                 n_outcomes: int, info: dict | None = None) -> float:
    """``alpha`` as a number: itself, or (``"heldout"``) :func:`heldout_alpha` of these train
    samples; the value used goes to ``info["alpha"]``."""
    value = heldout_alpha(t_group, t_ctx, t_out, n_outcomes) if alpha == HELDOUT else float(alpha)
    if info is not None:
        info["alpha"] = value
    return value


def pooled_distribution(train_group, train_ctx, train_outcome, query_group, query_ctx,
                        n_outcomes: int, alpha: float) -> np.ndarray:
    """The whole (n_queries, n_outcomes) log-probability table (for tests and small cases)."""
    out = np.empty((len(query_group), n_outcomes))
    for o in range(n_outcomes):
        out[:, o] = pooled_log_proba(train_group, train_ctx, train_outcome, query_group, query_ctx,
                                     np.full(len(query_group), o), n_outcomes, alpha)
    return out


def implied_log_proba(train_group: np.ndarray, train_ctx: np.ndarray, train_outcome: np.ndarray,
                      query_group: np.ndarray, query_ctx: np.ndarray, answers: np.ndarray,
                      n_outcomes: int, alpha: float | str, info: dict | None = None) -> np.ndarray:
    """log P(true outcome) per query of the pooled predictor, its alpha chosen by
    :func:`choose_alpha` on the train samples (what every world's implied predictor ends in)."""
    value = choose_alpha(alpha, train_group, train_ctx, train_outcome, n_outcomes, info)
    return pooled_log_proba(train_group, train_ctx, train_outcome, query_group, query_ctx,
                            answers, n_outcomes, value)
