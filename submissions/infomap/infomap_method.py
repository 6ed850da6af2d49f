"""Map-equation (Infomap) partition of the paper's transition graph.

The map equation (Rosvall & Bergstrom, PNAS 2008) scores a partition by the description length
of a random walk on the graph; Infomap minimises it.  Here the walk is the directed flow of the
paper's transition matrix ``T`` (rows cut to their strongest ``neighbours`` links, self-loops
dropped), two-level, with a fixed seed.  The Markov time ``t`` (Lambiotte & Rosvall, PRE 2012)
sets the scale: a longer walk between codings costs more to leave a module, so ``t > 1`` merges.

* unknown-k track: the map equation's own answer at ``markov_time`` (1.0 by default);
* known-k track: ``t`` bisected on the *train* graph (log scale) towards ``n_contingencies``
  modules; if no ``t`` gives exactly k, Infomap is asked for k modules at the closest ``t``.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from smcbench.graph import knn_sparsify

from ._pipeline import GraphPipeline


class Infomap(GraphPipeline):
    """Two-level directed Infomap of ``T``; Markov time chosen on train for known k."""

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None, num_trials: int = 5,
                 neighbours: int = 100, markov_time: float = 1.0, t_range: tuple = (0.05, 256.0),
                 n_bisections: int = 14, **kwargs):
        super().__init__(seed=seed, n_contingencies=n_contingencies, **kwargs)
        if not (isinstance(num_trials, int) and num_trials >= 1):
            raise ValueError(f"num_trials must be an integer >= 1, got {num_trials!r}")
        if not (isinstance(neighbours, int) and neighbours >= 1):
            raise ValueError(f"neighbours must be an integer >= 1, got {neighbours!r}")
        if not markov_time > 0 or not 0 < t_range[0] < t_range[1]:
            raise ValueError(f"markov_time and t_range must be positive, got {markov_time!r}, {t_range!r}")
        self.num_trials = num_trials
        self.neighbours = neighbours
        self.markov_time = float(markov_time)
        self.t_range = (float(t_range[0]), float(t_range[1]))
        self.n_bisections = n_bisections

    def partition(self, transitions: sp.csr_matrix) -> np.ndarray:
        """Infomap modules of ``T`` as group ids, one per state."""
        import infomap
        W = knn_sparsify(transitions, self.neighbours).tocoo()
        n = transitions.shape[0]
        network = infomap.Network()
        network.add_nodes(range(n))
        network.add_links(np.column_stack([W.row, W.col, W.data]))
        k = self.n_contingencies
        if k is None:
            labels = self._run(network, n, self.markov_time)
            self.info_ = {"markov_time": self.markov_time}
            return labels
        t, labels = self._bisect(network, n, k)
        if labels.max() + 1 != k:
            labels = self._run(network, n, t, preferred_number_of_modules=k)
        self.info_ = {"markov_time": round(t, 4), "k": int(labels.max()) + 1}
        return labels

    def _run(self, network, n: int, markov_time: float, **options) -> np.ndarray:
        import infomap
        result = infomap.run(network, seed=self.seed + 1, num_trials=self.num_trials, two_level=True,
                             directed=True, markov_time=markov_time, **options)
        modules = result.modules()
        ids = np.fromiter((modules.get(i, -1) for i in range(n)), dtype=np.int64, count=n)
        # isolated states (no link) get modules of their own; ids made consecutive
        lone = ids < 0
        ids[lone] = ids.max() + 1 + np.arange(lone.sum())
        return np.unique(ids, return_inverse=True)[1].astype(np.int64)

    def _bisect(self, network, n: int, k: int) -> tuple[float, np.ndarray]:
        """The Markov time (log-scale bisection) whose module count is closest to ``k``."""
        lo, hi = np.log(self.t_range[0]), np.log(self.t_range[1])
        best = None
        for _ in range(self.n_bisections):
            mid = (lo + hi) / 2
            labels = self._run(network, n, float(np.exp(mid)))
            count = int(labels.max()) + 1
            if best is None or abs(count - k) < abs(best[1] - k):
                best = (float(np.exp(mid)), count, labels)
            if count == k:
                break
            if count > k:
                lo = mid
            else:
                hi = mid
        return best[0], best[2]
