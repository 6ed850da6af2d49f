"""Does numba pay for the cloned HMM's forward pass?  Times the numpy recursion the submission
uses (vectorised over episodes and clones, a Python loop over time) against a numba kernel
(loops over episodes, time and clones), on random blocks of the wall's shape.

    python submissions/cscg/bench_forward.py [n_episodes] [n_steps] [n_clones] [n_blocks]
"""
from __future__ import annotations

import sys
import time

import numpy as np


def forward_numpy(blocks: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, float]:
    """Scaled forward messages, as ``ClonedHMM._forward_backward`` computes them."""
    n_ep, n_t = ids.shape[0], ids.shape[1] + 1
    C = blocks.shape[1]
    alpha = np.empty((n_ep, n_t, C))
    msg = np.full((n_ep, C), 1.0 / C)
    alpha[:, 0] = msg
    loglik = 0.0
    for t in range(1, n_t):
        msg = np.einsum("ei,eij->ej", msg, blocks[ids[:, t - 1]])
        norm = msg.sum(axis=1, keepdims=True)
        loglik += float(np.log(norm).sum())
        msg /= norm
        alpha[:, t] = msg
    return alpha, loglik


def forward_numba_kernel():
    """The same recursion compiled by numba (imported only here)."""
    import numba

    @numba.njit(cache=False)
    def forward(blocks, ids):
        n_ep, n_t1 = ids.shape
        C = blocks.shape[1]
        alpha = np.empty((n_ep, n_t1 + 1, C))
        loglik = 0.0
        for e in range(n_ep):
            for i in range(C):
                alpha[e, 0, i] = 1.0 / C
            for t in range(1, n_t1 + 1):
                b = blocks[ids[e, t - 1]]
                norm = 0.0
                for j in range(C):
                    s = 0.0
                    for i in range(C):
                        s += alpha[e, t - 1, i] * b[i, j]
                    alpha[e, t, j] = s
                    norm += s
                for j in range(C):
                    alpha[e, t, j] /= norm
                loglik += np.log(norm)
        return alpha, loglik
    return forward


def main(n_ep: int = 10, n_t: int = 20_000, C: int = 3, K: int = 10_000) -> None:
    rng = np.random.default_rng(0)
    blocks = rng.gamma(0.1, size=(K, C, C)) + 1e-12
    blocks /= blocks.sum(axis=2, keepdims=True)
    ids = rng.integers(0, K, (n_ep, n_t - 1))
    t0 = time.perf_counter()
    a_np, ll_np = forward_numpy(blocks, ids)
    t_np = time.perf_counter() - t0
    t0 = time.perf_counter()
    kernel = forward_numba_kernel()
    kernel(blocks[:2], ids[:1, :2])
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    a_nb, ll_nb = kernel(blocks, ids)
    t_nb = time.perf_counter() - t0
    assert np.allclose(a_np, a_nb) and np.isclose(ll_np, ll_nb)
    print(f"{n_ep} episodes x {n_t} steps, {C} clones: numpy {t_np:.3f} s, numba {t_nb:.4f} s "
          f"(+ {t_compile:.1f} s to compile), {t_np / t_nb:.0f}x")


if __name__ == "__main__":
    main(*[int(a) for a in sys.argv[1:]])
