"""The paper's toolkit, as composable sparse steps open to every method.

1. *Discretise* the sensorimotor experience into states (:mod:`smcbench.states`): k-means on
   standardised ``(sensor, motor)`` (wall; K = 430 in the paper), exact patch identity
   (objects), or a K = 10 codebook of receptive-field contents shared by the fields (retina).
2. *Count* transitions between the states of consecutive steps within episodes (absolute form,
   ``P(X_q | X_p)``), or the recurrence of the first scene's differential transitions
   ``(S_i, dM -> S_j)`` in later scenes (differential form), into a ``scipy.sparse`` matrix.
3. *Normalise and symmetrise*: ``T`` row-stochastic; the affinity ``(T + T^T) / 2`` with a zero
   diagonal (see :func:`smcbench.partition.symmetrize`).
4. *Partition* the states (:mod:`smcbench.partition`) and *map* the partition back to per-step
   labels, unseen states going to a fallback contingency.

No step loops over steps or edges in Python.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .partition import symmetrize

__all__ = ["transition_counts", "differential_counts", "recurrence_counts", "row_normalize",
           "symmetrize", "knn_sparsify", "labels_from_partition", "visual_field_map"]


# -- 2. counting -------------------------------------------------------------------------------
def transition_counts(states: np.ndarray, episode: np.ndarray, n_states: int) -> sp.csr_matrix:
    """Counts ``C[p, q]`` of consecutive steps p -> q within episodes (absolute form).

    Steps whose state is negative (unknown) are skipped.
    """
    i = np.nonzero(episode[1:] == episode[:-1])[0]
    a, b = states[i], states[i + 1]
    ok = (a >= 0) & (b >= 0)
    return sp.coo_matrix((np.ones(ok.sum()), (a[ok], b[ok])), shape=(n_states, n_states)).tocsr()


def differential_counts(states: np.ndarray, command: np.ndarray, episode: np.ndarray,
                        n_states: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """Counts of ``(S_i, dM_q -> S_j)`` over consecutive steps (differential form).

    Returns ``(C, commands)``: ``C`` has one row per (state, command) pair, row
    ``i * len(commands) + q``, and one column per next state, so that row-normalising it gives
    ``P(S_j | dM_q, S_i)``; ``commands`` lists the distinct displacements (rows of ``command``).
    """
    command = command.reshape(len(command), -1)
    i = np.nonzero(episode[1:] == episode[:-1])[0]
    j = i + 1
    commands, q = np.unique(command[j], axis=0, return_inverse=True)
    q = q.ravel()
    a, b = states[i], states[j]
    ok = (a >= 0) & (b >= 0)
    rows = a[ok] * len(commands) + q[ok]
    C = sp.coo_matrix((np.ones(ok.sum()), (rows, b[ok])),
                      shape=(n_states * len(commands), n_states)).tocsr()
    return C, commands


def recurrence_counts(states: np.ndarray, motor: np.ndarray, episode: np.ndarray,
                      n_states: int, reference: int | None = None) -> tuple[sp.csr_matrix, np.ndarray]:
    """How often each differential transition of the reference scene recurs in later scenes.

    The transition ``(S_i, dM -> S_j)`` of the reference episode (the first one by default) with
    ``dM = p(j) - p(i)`` recurs in episode e when both states are seen there at the same relative
    displacement, i.e. when they moved by the same translation ``p_e(i) - p_ref(i)``.  States that
    share a translation in an episode form a group; ``R = B B^T`` over the (state x group)
    incidence ``B`` counts, for every pair, the episodes in which their transition recurred (the
    reference episode included).  Returns ``(R, presence)``, presence[i] = episodes where state i
    was seen.  This is the paper's "keep track of the probability of encountering each initial
    transition", computed in one sparse product instead of a pass per scene.
    """
    motor = motor.reshape(len(motor), -1)
    ref = int(episode[0]) if reference is None else reference
    in_ref = (episode == ref) & (states >= 0)
    p_ref = np.full((n_states, motor.shape[1]), np.nan)
    p_ref[states[in_ref]] = motor[in_ref]
    known = (states >= 0)
    known[known] &= ~np.isnan(p_ref[states[known], 0])
    s, e, m = states[known], episode[known], motor[known]
    shift = np.rint(m - p_ref[s]).astype(np.int64)
    # one group per (episode, translation); each (state, episode) counted once
    key = np.column_stack([e, shift])
    _, group = np.unique(key, axis=0, return_inverse=True)
    group = group.ravel()
    pair = np.unique(np.column_stack([s, group, e]), axis=0)
    n_groups = int(group.max()) + 1 if len(group) else 0
    B = sp.csr_matrix((np.ones(len(pair)), (pair[:, 0], pair[:, 1])), shape=(n_states, n_groups))
    presence = np.bincount(np.unique(pair[:, [0, 2]], axis=0)[:, 0], minlength=n_states)
    return (B @ B.T).tocsr(), presence


# -- 3. normalisation --------------------------------------------------------------------------
def row_normalize(C: sp.spmatrix) -> sp.csr_matrix:
    """Row-stochastic ``T = D^-1 C``; empty rows stay empty."""
    C = sp.csr_matrix(C, dtype=np.float64)
    d = np.asarray(C.sum(axis=1)).ravel()
    inv = np.divide(1.0, d, out=np.zeros_like(d), where=d > 0)
    return sp.diags(inv) @ C


def knn_sparsify(W: sp.spmatrix, k: int) -> sp.csr_matrix:
    """Keep each row's ``k`` largest off-diagonal entries (a standard sparsification).

    Dense blocks (a background that persisted for many scenes) make expansion-based methods
    such as MCL cost O(n^3); the strongest k links per state keep the subgraph structure.
    """
    W = sp.csr_matrix(W, dtype=np.float64, copy=True)
    W.setdiag(0)
    W.eliminate_zeros()
    rows = np.repeat(np.arange(W.shape[0]), np.diff(W.indptr))
    order = np.lexsort((-W.data, rows))                     # by row, largest first
    rank = np.arange(W.nnz) - W.indptr[rows[order]]
    keep = order[rank < k]
    return sp.csr_matrix((W.data[keep], (rows[keep], W.indices[keep])), shape=W.shape)


# -- 4. back to steps --------------------------------------------------------------------------
def labels_from_partition(states: np.ndarray, partition: np.ndarray, fallback: int) -> np.ndarray:
    """Per-step contingency ids: the state's subgraph, or ``fallback`` for unknown states."""
    partition = np.asarray(partition, dtype=np.int64)
    out = np.full(len(states), int(fallback), dtype=np.int64)
    ok = states >= 0
    out[ok] = partition[states[ok]]
    return out


def visual_field_map(codes: np.ndarray, saccade: np.ndarray, n_saccades: int,
                     min_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Estimate, from transitions, which field b inherits which field a's content per saccade.

    ``codes`` (n_transitions, 2, n_fields) holds the field codes before and after each
    transition, ``saccade`` its saccade index.  For each (q, b), the source is the field a whose
    code best predicts b's next code (bias-corrected mutual information), accepted when that
    information is at least ``min_fraction`` of b's code entropy; else -1.  Returns the map and
    the (q, a, b) information table in bits.
    """
    from .metrics import mutual_information_bits
    n_fields = codes.shape[2]
    k = int(codes.max()) + 1
    info = np.zeros((n_saccades, n_fields, n_fields))
    ent = np.zeros((n_saccades, n_fields))
    for q in range(n_saccades):                      # 8 x 4 x 4: a fixed, tiny loop
        sel = saccade == q
        for b in range(n_fields):
            after = codes[sel, 1, b]
            p = np.bincount(after, minlength=k) / max(len(after), 1)
            ent[q, b] = -np.sum(p[p > 0] * np.log2(p[p > 0]))
            for a in range(n_fields):
                info[q, a, b] = mutual_information_bits(codes[sel, 0, a], after, k)
    best = info.argmax(axis=1)                                       # (q, b)
    top = np.take_along_axis(info, best[:, None, :], axis=1)[:, 0, :]
    vf = np.where(top >= min_fraction * np.maximum(ent, 1e-12), best, -1).astype(np.int64)
    return vf, info
