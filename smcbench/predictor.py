"""The predictor a partition implies: outcome statistics pooled per contingency.

For a method that labels steps but does not answer queries itself, the evaluator estimates, on
the train split, ``P(outcome | contingency, context)`` with add-alpha smoothing, and scores the
test queries with it.  Each world says what a step's *context* and *outcome* are, from
observations only:

* wall: context = the motor angle's bin, outcome = the distance reading's bin, so a query
  "what will I read at theta*?" is answered by the readings seen at that angle in the same
  contingency;
* objects: the train samples are the observed small moves (displacements no larger than the
  queries'), grouped by the contingency of the starting step; outcome = the index of the patch
  reached in the query alphabet (or "novel").  A query "what after moving by dM from here?" is
  answered by where small moves from the same contingency led: onto its own patches, or off it;
* retina: the method's visual-field map replaces the partition (see :func:`retina_log_proba`).

The *marginal predictor* is the same model with a single contingency.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

#: motor bins of the wall's context
WALL_MOTOR_BINS = 20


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


def _alpha(alpha: float | str, t_group, t_ctx, t_out, n_outcomes: int, info: dict | None) -> float:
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


def wall_features(world, motor: np.ndarray, sensor: np.ndarray | None = None):
    """(context, outcome) of wall steps or targets: motor-angle bin and reading bin."""
    edges = np.linspace(-world.theta_max, world.theta_max, WALL_MOTOR_BINS + 1)[1:-1]
    ctx = np.searchsorted(edges, motor.reshape(-1)).astype(np.int64)
    outcome = None if sensor is None else world.outcome_bin(sensor.reshape(-1))
    return ctx, outcome


def objects_outcome(alphabet: Mapping[str, np.ndarray], sensor: np.ndarray,
                    tolerance: float = 0.0) -> np.ndarray:
    """Index of each patch in the query alphabet, or len(alphabet) for a novel patch.

    ``tolerance`` > 0 matches the nearest alphabet patch within that Euclidean distance (noisy
    sensors); 0 means exact identity.
    """
    vocab = alphabet["outcomes"]
    if tolerance <= 0 or len(vocab) == 0:
        from .worlds.objects import _lookup
        return _lookup(vocab, sensor)
    from scipy.spatial import cKDTree
    _, idx = cKDTree(vocab.astype(np.float64)).query(sensor.astype(np.float64),
                                                     distance_upper_bound=tolerance)
    return np.minimum(idx, len(vocab)).astype(np.int64)


def implied_log_proba(world, train_obs, train_labels, test_labels, queries, answers,
                      alpha: float | str, info: dict | None = None) -> np.ndarray:
    """log P(true outcome) per query under the predictor implied by a partition.

    ``alpha`` is the smoothing strength, or ``"heldout"`` to choose it for this partition on
    held-out train samples (:func:`heldout_alpha`); the value used goes to ``info["alpha"]``.
    """
    q_group = np.asarray(test_labels)[queries.step]
    if world.name == "wall":
        t_ctx, t_out = wall_features(world, train_obs.motor, train_obs.sensor)
        q_ctx, _ = wall_features(world, queries.target)
        t_group = np.asarray(train_labels)
    elif world.name == "objects":
        i, j = train_obs.transitions()
        small = np.abs(train_obs.command[j]).max(axis=1) <= world.query_max_step
        i, j = i[small], j[small]
        t_group = np.asarray(train_labels)[i]
        t_out = objects_outcome(queries.alphabet, train_obs.sensor[j], world.outcome_tolerance)
        t_ctx = np.zeros(len(i), np.int64)
        q_ctx = np.zeros(len(queries), np.int64)
    else:
        raise ValueError(f"no partition-implied predictor for world {world.name!r}")
    alpha = _alpha(alpha, t_group, t_ctx, t_out, queries.n_outcomes, info)
    return pooled_log_proba(t_group, t_ctx, t_out, q_group, q_ctx, answers,
                            queries.n_outcomes, alpha)


def retina_log_proba(world, train_obs, test_obs, vf_map: np.ndarray, queries, answers,
                     alpha: float | str, info: dict | None = None) -> np.ndarray:
    """log P(true code) per query when predicting field b after saccade q from its source field.

    With ``vf_map[q, b] = a``, the code of field b after saccade q is predicted from the code of
    field a before it, with statistics P(code_b' | q, code_a) counted on train transitions;
    where the map says -1, from P(code_b' | q) alone.  The marginal is the map of all -1.
    """
    codebook = queries.alphabet["codebook"]
    pix = world.field_pixels()
    k = world.n_codes

    def codes(obs):
        return world.encode(codebook, obs.sensor[:, pix].reshape(len(obs), len(pix), -1))

    c_train, c_test = codes(train_obs), codes(test_obs)
    i, j = train_obs.transitions()
    sacc = _saccade_index(world, train_obs.command[j])
    n_f = world.n_fields
    q_sacc = queries.target[:, 0].astype(np.int64)
    q_field = queries.target[:, 1].astype(np.int64)
    src = np.asarray(vf_map)[q_sacc, q_field]
    q_src_code = np.where(src >= 0, c_test[queries.step, np.maximum(src, 0)], k)  # k = "no source"
    # train samples: for every transition and every field b, the source code per the map
    b = np.tile(np.arange(n_f), len(i))
    s = np.repeat(sacc, n_f)
    a = np.asarray(vf_map)[s, b]
    t_src_code = np.where(a >= 0, c_train[np.repeat(i, n_f), np.maximum(a, 0)], k)
    t_out = c_train[np.repeat(j, n_f), b]
    group = s * n_f + b
    # samples are transition-major; contiguous folds then hold whole stretches of scenes
    alpha = _alpha(alpha, group, t_src_code, t_out, k, info)
    return pooled_log_proba(group, t_src_code, t_out, q_sacc * n_f + q_field, q_src_code, answers,
                            k, alpha)


def _saccade_index(world, command: np.ndarray) -> np.ndarray:
    """Index of each command in the world's saccade set."""
    match = np.all(command[:, None, :] == world.commands[None, :, :], axis=2)
    return match.argmax(axis=1).astype(np.int64)
