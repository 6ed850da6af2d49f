"""The predictor a partition implies: outcome statistics pooled per contingency.

For a method that labels steps but does not answer queries itself, the evaluator estimates, on
the train split, ``P(outcome | contingency, context)`` with add-alpha smoothing, and scores the
test queries with it.  This module is the world-free estimator; each world says, in its
``implied_log_proba``, what a sample's *group*, *context* and *outcome* are, from observations
only:

* wall: context = the motor angle's bin, outcome = the distance reading's bin, so a query
  "what will I read at theta*?" is answered by the readings seen at that angle in the same
  contingency (alpha is chosen on counterfactual train pairs: the label of one step, the
  reading of a later or earlier step of its episode at another angle);
* objects: the train samples are the observed moves as long as the queries' that land on an
  object, grouped by the contingency of the starting step, with the move itself as context;
  outcome = the index of the patch reached in the query alphabet.  A query "which object patch
  after moving by dM from here?" is answered by where the same move from the same contingency
  led (backing off to the contingency's outcomes where the move was rarely seen); where the
  world sets ``context_reading`` (objects-local) the context is the move and the patch read
  before it, so a label gains only what the reading cannot say (which object holds a tile that
  several objects share);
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
                     n_outcomes: int, alpha: float, backoff: bool = False) -> np.ndarray:
    """log P(query_outcome | group, ctx) with add-alpha smoothing, one value per query.

    Groups and contexts are arbitrary non-negative integers; a group never seen in train gets
    the uniform distribution.  The full distribution over outcomes is normalised by
    construction: (n[g,x,o] + alpha K b[o]) / (n[g,x] + alpha K), K = n_outcomes, with the
    base b uniform (1/K: plain add-alpha), or with ``backoff`` the group's own context-free
    estimate b[o] = (n[g,o] + alpha) / (n[g] + alpha K): a context seen rarely then falls back
    on its group instead of on the uniform (for contexts too many to fill, like the moves).
    """
    n_ctx = int(max(train_ctx.max(initial=0), query_ctx.max(initial=0))) + 1
    _, g_inv = np.unique(np.concatenate([train_group, query_group]), return_inverse=True)
    tg, qg = g_inv[: len(train_group)].astype(np.int64), g_inv[len(train_group):].astype(np.int64)
    counts = _query_counts(tg, train_ctx, train_outcome, qg, query_ctx, query_outcome,
                           n_ctx, n_outcomes, backoff)
    return _log_estimate(*counts, np.float64(alpha), n_outcomes)


def _query_counts(tg, tx, to, qg, qx, qo, n_ctx: int, n_outcomes: int, backoff: bool):
    """Counts (n[g,x], n[g,x,o], n[g], n[g,o]) of each query's keys among the train samples
    (the last two None without back-off)."""
    gx_train, gx_query = tg * n_ctx + tx, qg * n_ctx + qx
    n_gx = _keys_lookup(gx_train, gx_query).astype(np.float64)
    n_gxo = _keys_lookup(gx_train * n_outcomes + to, gx_query * n_outcomes + qo).astype(np.float64)
    if not backoff:
        return n_gx, n_gxo, None, None
    n_g = _keys_lookup(tg, qg).astype(np.float64)
    n_go = _keys_lookup(tg * n_outcomes + to, qg * n_outcomes + qo).astype(np.float64)
    return n_gx, n_gxo, n_g, n_go


def _log_estimate(n_gx, n_gxo, n_g, n_go, alpha, n_outcomes: int) -> np.ndarray:
    """log of the smoothed estimate of :func:`pooled_log_proba`; ``alpha`` a number or a column
    of numbers (one row each)."""
    k = n_outcomes
    base = 1.0 / k if n_g is None else (n_go + alpha) / (n_g + alpha * k)
    return np.log(n_gxo + alpha * k * base) - np.log(n_gx + alpha * k)


#: smoothing strengths tried when alpha is chosen on held-out train data (10^-4 .. 10^3, three
#: per decade): wide, because with little data the marginal wants alpha near 10 and beyond
ALPHA_GRID = np.round(np.geomspace(1e-4, 1e3, 22), 6)
#: contiguous folds of the train samples for choosing alpha
ALPHA_FOLDS = 5
HELDOUT = "heldout"


def heldout_alpha(train_group: np.ndarray, train_ctx: np.ndarray, train_outcome: np.ndarray,
                  n_outcomes: int, grid: np.ndarray = ALPHA_GRID, folds: int = ALPHA_FOLDS,
                  pairs: tuple[np.ndarray, np.ndarray] | None = None,
                  backoff: bool = False) -> float:
    """The alpha of :func:`pooled_log_proba` (with ``backoff`` or not) that best predicts
    held-out train queries.

    The samples (in step order) are cut into ``folds`` contiguous blocks, so that a held-out
    block holds whole stretches of episodes, with environmental states the other blocks may
    never have seen, as the test split does.  Each block's queries are predicted from the
    counts of the other blocks; the grid value with the highest total log-likelihood wins (the
    smallest on a tie).  Tuning per model is what keeps a fixed alpha from flattering sparse
    partitions: with little data, one alpha for all makes a random partition (thin counts,
    flatter predictions) beat the marginal on unseen states.

    The held-out queries must be built like the test queries.  Without ``pairs`` each sample is
    its own query (right when a sample already is a counterfactual move, as the objects' and
    the retina's are).  With ``pairs = (source, dest)`` (sample indices) a query asks, from the
    group of sample ``source``, for the outcome of sample ``dest`` in ``dest``'s context: a
    counterfactual query on train.  Asking a sample's own outcome instead rewards labels that
    encode the reading itself (sensor quantiles get alpha ~ 0 and lose bits on every real query).
    Only pairs inside one block are asked.
    """
    n = len(train_group)
    grid = np.asarray(grid, dtype=np.float64)
    if n < 2 * folds:
        return float(grid[len(grid) // 2])
    n_ctx = int(train_ctx.max(initial=0)) + 1
    _, g = np.unique(train_group, return_inverse=True)
    g = g.astype(np.int64).ravel()
    if pairs is None:
        source = dest = np.arange(n)
    else:
        source, dest = (np.asarray(p, np.int64) for p in pairs)
    edges = np.linspace(0, n, folds + 1).astype(np.int64)
    fold_of = np.searchsorted(edges, np.arange(n), side="right") - 1
    q_fold = np.where(fold_of[source] == fold_of[dest], fold_of[source], -1)
    total = np.zeros(len(grid))
    for f, (a, b) in enumerate(zip(edges[:-1], edges[1:])):   # a handful of folds, vectorised
        rest = np.r_[0:a, b:n]
        src, dst = source[q_fold == f], dest[q_fold == f]
        counts = _query_counts(g[rest], train_ctx[rest], train_outcome[rest], g[src],
                               train_ctx[dst], train_outcome[dst], n_ctx, n_outcomes, backoff)
        total += _log_estimate(*counts, grid[:, None], n_outcomes).sum(axis=1)
    return float(grid[int(np.argmax(total))])


def choose_alpha(alpha: float | str, t_group: np.ndarray, t_ctx: np.ndarray, t_out: np.ndarray,
                 n_outcomes: int, info: dict | None = None,
                 pairs: tuple[np.ndarray, np.ndarray] | None = None,
                 backoff: bool = False) -> float:
    """``alpha`` as a number: itself, or (``"heldout"``) :func:`heldout_alpha` of these train
    samples (and counterfactual ``pairs``); the value used goes to ``info["alpha"]``."""
    value = (heldout_alpha(t_group, t_ctx, t_out, n_outcomes, pairs=pairs, backoff=backoff)
             if alpha == HELDOUT else float(alpha))
    if info is not None:
        info["alpha"] = value
    return value


def pooled_distribution(train_group, train_ctx, train_outcome, query_group, query_ctx,
                        n_outcomes: int, alpha: float, backoff: bool = False) -> np.ndarray:
    """The whole (n_queries, n_outcomes) log-probability table (for tests and small cases)."""
    out = np.empty((len(query_group), n_outcomes))
    for o in range(n_outcomes):
        out[:, o] = pooled_log_proba(train_group, train_ctx, train_outcome, query_group, query_ctx,
                                     np.full(len(query_group), o), n_outcomes, alpha, backoff)
    return out


def implied_log_proba(train_group: np.ndarray, train_ctx: np.ndarray, train_outcome: np.ndarray,
                      query_group: np.ndarray, query_ctx: np.ndarray, answers: np.ndarray,
                      n_outcomes: int, alpha: float | str, info: dict | None = None,
                      pairs: tuple[np.ndarray, np.ndarray] | None = None,
                      backoff: bool = False) -> np.ndarray:
    """log P(true outcome) per query of the pooled predictor, its alpha chosen by
    :func:`choose_alpha` on the train samples (what every world's implied predictor ends in)."""
    value = choose_alpha(alpha, train_group, train_ctx, train_outcome, n_outcomes, info, pairs,
                         backoff)
    return pooled_log_proba(train_group, train_ctx, train_outcome, query_group, query_ctx,
                            answers, n_outcomes, value, backoff)
