"""Baseline 1, the paper's method: Ng-Jordan-Weiss spectral clustering of the symmetrised T."""
from __future__ import annotations

import numpy as np

from smcbench import partition

from ._pipeline import Pipeline


class Spectral(Pipeline):
    """NJW spectral clustering (sparse ``eigsh``); k = ``n_contingencies``, or the eigengap.

    In the unknown-k track k is the position of the largest gap among the top ``k_max``
    eigenvalues of the normalised affinity (on the wall this finds far more than 15 groups:
    the chains of each wall are long and weakly linked).
    """

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None, k_max: int = 60,
                 **kwargs):
        super().__init__(seed=seed, n_contingencies=n_contingencies, **kwargs)
        self.k_max = k_max

    def _partition(self, affinity, transitions) -> np.ndarray:
        k = self.n_contingencies
        if k is None:
            k = partition.eigengap_k(affinity, min(self.k_max, affinity.shape[0] - 2), self.seed)
        self.k_ = int(k)
        return partition.spectral_partition(affinity, self.k_, self.seed)
