"""An action-conditioned cloned HMM (the learning core of a clone-structured cognitive graph).

Each discrete observation ``x`` owns ``n_clones`` hidden clones and emits deterministically from
them; the hidden state moves between clones by a transition matrix per action.  Only the blocks
``T[a][clones(x), clones(x')]`` of observed triples ``(x, a, x')`` can ever carry mass, so the
model stores one ``C x C`` block per distinct train triple (the sparse form of George et al.'s
CSCG) and normalises the rows of each ``(x, a)`` group together.

Baum-Welch is restricted to the clones of each step's observation: the forward and backward
recursions are sequential in time but run over all episodes at once (one ``C``-vector per
episode and step, scaled to sum 1); the expected transition counts are then accumulated for
all steps in one pass.  Both are loops over episodes, time and clones compiled by numba
(``bench_forward.py`` measures them against the numpy recursion, a Python loop over time
vectorised over episodes: 24x faster on the wall's shape).
"""
from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp


@numba.njit(cache=False)
def _forward_backward(blocks, ids, valid):
    """Forward and backward messages per episode, each scaled to sum 1 at every step; the
    log-likelihood is the sum of the forward scales at the valid steps."""
    n_ep, n_t = valid.shape
    C = blocks.shape[1]
    alpha = np.empty((n_ep, n_t, C))
    beta = np.empty((n_ep, n_t, C))
    loglik = 0.0
    for e in range(n_ep):
        for i in range(C):
            alpha[e, 0, i] = 1.0 / C
        for t in range(1, n_t):
            b = ids[e, t - 1]
            norm = 0.0
            for j in range(C):
                s = 0.0
                for i in range(C):
                    s += alpha[e, t - 1, i] * blocks[b, i, j]
                alpha[e, t, j] = s
                norm += s
            norm = max(norm, 1e-300)
            if valid[e, t]:
                loglik += np.log(norm)
            for j in range(C):
                alpha[e, t, j] /= norm
        for i in range(C):
            beta[e, n_t - 1, i] = 1.0
        for t in range(n_t - 2, -1, -1):
            b = ids[e, t]
            norm = 0.0
            for i in range(C):
                s = 0.0
                for j in range(C):
                    s += blocks[b, i, j] * beta[e, t + 1, j]
                beta[e, t, i] = s
                norm += s
            norm = max(norm, 1e-300)
            for i in range(C):
                beta[e, t, i] /= norm
    return alpha, beta, loglik


@numba.njit(cache=False)
def _expected_counts(blocks, ids, alpha, beta, n_triples):
    """Posterior of each clone pair of each transition, summed per train triple (ids at or
    above ``n_triples`` are backoff, uniform or identity blocks and are not counted)."""
    n_ep, n_t1 = ids.shape
    C = blocks.shape[1]
    counts = np.zeros((n_triples, C, C))
    xi = np.empty((C, C))
    for e in range(n_ep):
        for t in range(n_t1):
            k = ids[e, t]
            if k >= n_triples:
                continue
            total = 0.0
            for i in range(C):
                for j in range(C):
                    v = alpha[e, t, i] * blocks[k, i, j] * beta[e, t + 1, j]
                    xi[i, j] = v
                    total += v
            total = max(total, 1e-300)
            for i in range(C):
                for j in range(C):
                    counts[k, i, j] += xi[i, j] / total
    return counts


def episode_layout(episode: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, valid)``: ``rows[e, t]`` the row of step t of episode e (episodes as contiguous
    runs of equal ids, in order), padded with 0 where ``valid`` is False."""
    episode = np.asarray(episode)
    if episode.ndim != 1 or len(episode) == 0:
        raise ValueError(f"episode must be a non-empty 1-D array, got shape {episode.shape}")
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    lengths = np.diff(np.r_[starts, len(episode)])
    t = np.arange(lengths.max())
    valid = t[None, :] < lengths[:, None]
    rows = np.where(valid, starts[:, None] + t[None, :], 0)
    return rows, valid


class ClonedHMM:
    """Cloned HMM with action-conditioned transitions, fitted by restricted Baum-Welch.

    ``fit(x, a, episode)``: ``x[t]`` the observation symbol of step t (``0..n_symbols-1``),
    ``a[t]`` the action taken from step t to step t+1 (``0..n_actions-1``; the last step of an
    episode is ignored), episodes contiguous.  ``pseudocount`` is added to every stored block
    entry at each M-step (smoothing among observed triples); EM stops after ``n_iter``
    iterations or when the train log-likelihood per step improves by less than ``tol``.
    EM starts from blocks of Gamma(``init_concentration``) entries (rows then normalised): a
    small concentration makes each clone's start nearly deterministic, so a clone's identity
    survives a long aliased stretch (uniform-like random blocks mix it away within a few steps
    and EM then stalls at the clone-free solution).
    """

    def __init__(self, n_symbols: int, n_actions: int, n_clones: int = 10,
                 pseudocount: float = 1e-3, n_iter: int = 50, tol: float = 1e-4,
                 init_concentration: float = 0.1, seed: int = 0):
        for name, value, low in (("n_symbols", n_symbols, 1), ("n_actions", n_actions, 1),
                                 ("n_clones", n_clones, 1), ("n_iter", n_iter, 0)):
            if not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if not pseudocount >= 0:
            raise ValueError(f"pseudocount must be >= 0, got {pseudocount!r}")
        self.n_symbols, self.n_actions, self.n_clones = int(n_symbols), int(n_actions), int(n_clones)
        if not init_concentration > 0:
            raise ValueError(f"init_concentration must be > 0, got {init_concentration!r}")
        self.pseudocount, self.n_iter, self.tol, self.seed = pseudocount, int(n_iter), tol, seed
        self.init_concentration = init_concentration

    # -- triples and blocks ----------------------------------------------------------------------
    def _keys(self, x: np.ndarray, a: np.ndarray, x_next: np.ndarray) -> np.ndarray:
        return (x * self.n_actions + a) * self.n_symbols + x_next

    def _step_blocks(self, x: np.ndarray, a: np.ndarray, rows: np.ndarray,
                     valid: np.ndarray) -> np.ndarray:
        """Block id of each step's outgoing transition ``(e, t) -> (e, t+1)``: a train triple's
        id, the action-pooled backoff block of ``(x, x')`` for a triple never seen in train,
        the uniform block if ``(x, x')`` was never seen at all, the identity after the end."""
        nxt = valid[:, 1:]
        src, dst = rows[:, :-1], rows[:, 1:]
        keys = self._keys(x[src], a[src], x[dst])
        pos = np.clip(np.searchsorted(self.keys_, keys), 0, len(self.keys_) - 1)
        found = self.keys_[pos] == keys
        pair = x[src] * self.n_symbols + x[dst]
        ppos = np.clip(np.searchsorted(self.pair_keys_, pair), 0, len(self.pair_keys_) - 1)
        pfound = self.pair_keys_[ppos] == pair
        ids = np.where(found, pos, np.where(pfound, self.n_triples_ + ppos, self.uniform_id_))
        return np.where(nxt, ids, self.identity_id_).astype(np.int64)

    def _normalise(self, counts: np.ndarray) -> np.ndarray:
        """Rows of each ``(x, a)`` group of triples sum to 1 over the group's blocks."""
        rowsum = self.group_matrix_ @ counts.sum(axis=2)              # (n_groups, C)
        return counts / np.maximum(rowsum[self.group_], 1e-300)[:, :, None]

    def _all_blocks(self) -> np.ndarray:
        """Train blocks, then the backoff blocks, the uniform block and the identity."""
        C = self.n_clones
        return np.concatenate([self.blocks_, self.backoff_, np.full((1, C, C), 1.0 / C),
                               np.eye(C)[None]], axis=0)

    # -- inference --------------------------------------------------------------------------------
    def _forward_backward(self, blocks: np.ndarray, ids: np.ndarray,
                          valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Scaled messages ``alpha, beta`` of shape ``(n_episodes, n_t, C)`` and the log-likelihood
        (of the clone sequence given the observations, under the uniform start)."""
        return _forward_backward(blocks, np.ascontiguousarray(ids), np.ascontiguousarray(valid))

    def _expected_counts(self, blocks: np.ndarray, ids: np.ndarray, alpha: np.ndarray,
                         beta: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Sum over train steps of the posterior of each clone pair, per train triple."""
        return _expected_counts(blocks, np.ascontiguousarray(ids), alpha, beta, self.n_triples_)

    # -- fit / posterior -------------------------------------------------------------------------
    def fit(self, x: np.ndarray, a: np.ndarray, episode: np.ndarray) -> "ClonedHMM":
        """Learn the per-triple transition blocks by EM from a seeded random start."""
        x, a = self._check(x, a, episode)
        rows, valid = episode_layout(episode)
        src, dst = rows[:, :-1][valid[:, 1:]], rows[:, 1:][valid[:, 1:]]
        if len(src) == 0:
            raise ValueError("no transitions: every episode has a single step")
        keys, inverse = np.unique(self._keys(x[src], a[src], x[dst]), return_inverse=True)
        self.keys_ = keys
        self.n_triples_ = K = len(keys)
        self.triple_src_ = keys // (self.n_actions * self.n_symbols)
        self.triple_dst_ = keys % self.n_symbols
        group_keys, self.group_ = np.unique(keys // self.n_symbols, return_inverse=True)
        self.group_matrix_ = sp.csr_matrix((np.ones(K), (self.group_, np.arange(K))),
                                           shape=(len(group_keys), K))
        self.pair_keys_ = np.unique(x[src] * self.n_symbols + x[dst])
        self.uniform_id_ = K + len(self.pair_keys_)
        self.identity_id_ = self.uniform_id_ + 1
        rng = np.random.default_rng(self.seed)
        C = self.n_clones
        self.blocks_ = self._normalise(rng.gamma(self.init_concentration, size=(K, C, C)) + 1e-12)
        self.backoff_ = np.full((len(self.pair_keys_), C, C), 1.0 / C)
        ids = self._step_blocks(x, a, rows, valid)
        n_steps = max(int(valid.sum()), 1)
        self.loglik_ = []
        for _ in range(self.n_iter):
            blocks = self._all_blocks()
            alpha, beta, loglik = self._forward_backward(blocks, ids, valid)
            self.loglik_.append(loglik / n_steps)
            counts = self._expected_counts(blocks, ids, alpha, beta, valid)
            self.blocks_ = self._normalise(counts + self.pseudocount)
            if len(self.loglik_) > 1 and self.loglik_[-1] - self.loglik_[-2] < self.tol:
                break
        self.counts_ = counts if self.n_iter else np.zeros((K, C, C))
        self._fit_backoff()
        self.n_iter_ = len(self.loglik_)
        return self

    def _fit_backoff(self) -> None:
        """Action-pooled blocks of each observed pair ``(x, x')``, for unseen test triples."""
        C = self.n_clones
        pair = self.triple_src_ * self.n_symbols + self.triple_dst_
        pos = np.searchsorted(self.pair_keys_, pair)
        pooled = np.zeros((len(self.pair_keys_), C * C))
        np.add.at(pooled, pos, (self.counts_ + self.pseudocount).reshape(-1, C * C))
        pooled = pooled.reshape(-1, C, C)
        self.backoff_ = pooled / np.maximum(pooled.sum(axis=2, keepdims=True), 1e-300)

    def posterior(self, x: np.ndarray, a: np.ndarray, episode: np.ndarray) -> np.ndarray:
        """``(n, C)`` posterior of each step's clone given its whole episode (forward-backward)."""
        x, a = self._check(x, a, episode)
        rows, valid = episode_layout(episode)
        ids = self._step_blocks(x, a, rows, valid)
        alpha, beta, _ = self._forward_backward(self._all_blocks(), ids, valid)
        gamma = alpha * beta
        gamma /= np.maximum(gamma.sum(axis=2, keepdims=True), 1e-300)
        out = np.empty((len(x), self.n_clones))
        out[rows[valid]] = gamma[valid]
        return out

    def clone_graph(self) -> sp.csr_matrix:
        """Expected train transitions between clones (clone ``x * C + c``), summed over actions."""
        C = self.n_clones
        i, j = np.meshgrid(np.arange(C), np.arange(C), indexing="ij")
        rows = (self.triple_src_[:, None, None] * C + i[None]).ravel()
        cols = (self.triple_dst_[:, None, None] * C + j[None]).ravel()
        n = self.n_symbols * C
        return sp.csr_matrix((self.counts_.ravel(), (rows, cols)), shape=(n, n))

    def next_symbol_proba(self, x: np.ndarray, clone_post: np.ndarray,
                          a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distribution of the next symbol after action ``a`` from clone posterior ``clone_post``
        at symbol ``x``: ``(query_index, symbol, probability)`` triples as two arrays
        ``(q, sym)`` and ``p`` (sparse: only observed triples carry mass); rows of a query whose
        ``(x, a)`` was never seen in train get no entries."""
        group_keys = self.keys_ // self.n_symbols
        key = x * self.n_actions + a
        lo = np.searchsorted(group_keys, key, side="left")
        hi = np.searchsorted(group_keys, key, side="right")
        n = hi - lo
        q = np.repeat(np.arange(len(x)), n)
        k = np.repeat(lo, n) + np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        p = np.einsum("ni,nij->n", clone_post[q], self.blocks_[k])
        return np.stack([q, self.triple_dst_[k]]), p

    def _check(self, x, a, episode) -> tuple[np.ndarray, np.ndarray]:
        x, a = np.asarray(x, dtype=np.int64), np.asarray(a, dtype=np.int64)
        if x.shape != a.shape or x.ndim != 1 or len(x) != len(np.asarray(episode)):
            raise ValueError(f"x, a and episode must be 1-D of one length, got {x.shape}, "
                             f"{a.shape}, {np.shape(episode)}")
        if len(x) and (x.min() < 0 or x.max() >= self.n_symbols):
            raise ValueError(f"symbols must lie in 0..{self.n_symbols - 1}")
        if len(a) and (a.min() < 0 or a.max() >= self.n_actions):
            raise ValueError(f"actions must lie in 0..{self.n_actions - 1}")
        return x, a
