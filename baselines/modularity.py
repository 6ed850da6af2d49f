"""Baseline 3: modularity maximisation (Louvain, igraph) of the symmetrised transition matrix."""
from __future__ import annotations

import numpy as np

from smcbench import partition

from ._pipeline import Pipeline


class Modularity(Pipeline):
    """Louvain modularity maximisation with a fixed seed (python-igraph's multilevel).

    Unknown-k: ``resolution`` (1.0, plain modularity).  Known-k: the resolution, found by
    bisection on a log scale over the *train* graph, whose partition has ``n_contingencies``
    communities (or the closest count found in ``max_steps`` tries).
    """

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None,
                 resolution: float = 1.0, backend: str = "igraph", max_steps: int = 14, **kwargs):
        super().__init__(seed=seed, n_contingencies=n_contingencies, **kwargs)
        self.resolution = resolution
        self.backend = backend
        self.max_steps = max_steps

    def _partition(self, affinity, transitions) -> np.ndarray:
        k = self.n_contingencies
        graph = partition.ModularityGraph(affinity, self.backend)   # built once for every try
        if k is None:
            self.resolution_ = float(self.resolution)
            return graph.partition(self.seed, self.resolution_)
        lo, hi = np.log(1e-3), np.log(1e3)
        best = None
        res = float(self.resolution)
        for _ in range(self.max_steps):
            labels = graph.partition(self.seed, res)
            count = int(labels.max()) + 1
            if best is None or abs(count - k) < abs(best[0] - k):
                best = (count, res, labels)
            if count == k:
                break
            if count < k:
                lo = np.log(res)
            else:
                hi = np.log(res)
            res = float(np.exp((lo + hi) / 2))
        _, self.resolution_, labels = best
        return labels
