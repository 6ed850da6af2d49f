"""Baseline 2: Markov clustering (van Dongen) of the transition matrix, in scipy.sparse."""
from __future__ import annotations

import numpy as np

from smcbench import partition
from smcbench.graph import knn_sparsify

from ._pipeline import Pipeline



#: inflations tried, in order, when the number of contingencies is known
INFLATIONS = (1.2, 1.3, 1.4, 1.6, 1.8, 2.0, 2.5, 3.0, 4.0)


class MarkovClustering(Pipeline):
    """MCL on the directed transition matrix ``T`` (rows are sources).

    Rows are first cut to their ``neighbours`` strongest links (:func:`smcbench.graph.knn_sparsify`):
    the objects graph has dense blocks on which expansion would cost O(n^3).
    Unknown-k: a fixed ``inflation`` (1.4: inflation 2 over-splits these graphs as they grow).
    Known-k: the inflation in :data:`INFLATIONS` whose clustering of the *train* graph has the
    number of clusters closest to ``n_contingencies`` (ties: the smaller inflation) — a rule on
    the train split, never on truth.  ``directed=False`` clusters the symmetrised affinity.
    """

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None,
                 inflation: float = 1.4, directed: bool = True, neighbours: int = 100,
                 **kwargs):
        super().__init__(seed=seed, n_contingencies=n_contingencies, **kwargs)
        self.inflation = inflation
        self.directed = directed
        self.neighbours = neighbours

    def _partition(self, affinity, transitions) -> np.ndarray:
        graph = knn_sparsify(transitions if self.directed else affinity, self.neighbours)
        if self.n_contingencies is None:
            self.inflation_ = float(self.inflation)
            return partition.markov_partition(graph, inflation=self.inflation_)
        best = None
        for inflation in INFLATIONS:
            labels = partition.markov_partition(graph, inflation=inflation)
            gap = abs(int(labels.max()) + 1 - self.n_contingencies)
            if best is None or gap < best[0]:
                best = (gap, inflation, labels)
            if gap == 0:
                break
        _, self.inflation_, labels = best
        return labels
