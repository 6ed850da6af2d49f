"""The paper's pipeline, for the bodies a submission's own model does not describe.

This file is copied, byte for byte, into the folders of the submissions whose model is written
for one body only (``sticky_hmm``: the wall's continuous motor; ``cscg``: no receptive fields),
beside the shared ``_pipeline.py`` (a test keeps the copies identical).  On the other bodies
such a submission runs :class:`PaperPipeline` instead, so that it has a record on every dataset,
and says so in its ``summary_`` (``"model": FALLBACK``): the leaderboard marks those cells, which
then hold the paper's own pipeline's number, not the submission's model.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from smcbench import graph, partition
from smcbench.states import sensorimotor_form

from ._pipeline import GraphPipeline

#: the ``summary_["model"]`` of a run that fell back to the paper's pipeline
FALLBACK = "paper pipeline (fallback)"


class PaperPipeline(GraphPipeline):
    """The paper's states and graph (``_pipeline.py``) and its NJW spectral partition: k given,
    or the eigengap of the graph's spectrum up to ``k_max``."""

    def __init__(self, *, k_max: int = 60, **kwargs):
        super().__init__(**kwargs)
        self.k_max = k_max

    def partition(self, transitions: sp.csr_matrix) -> np.ndarray:
        """NJW spectral partition of the symmetrised graph (the paper's step)."""
        affinity = graph.symmetrize(transitions)
        k = self.n_contingencies
        if k is None:
            k = partition.eigengap_k(affinity, min(self.k_max, affinity.shape[0] - 2), self.seed)
        self.info_ = {"k": int(k)}
        return partition.spectral_partition(affinity, int(k), self.seed)

    def fit(self, obs) -> "PaperPipeline":
        super().fit(obs)
        self.summary_ = {"model": FALLBACK, **self.summary_}
        return self


class FallbackMixin:
    """For a submission whose model describes some bodies only: :meth:`_fit_fallback` runs
    :class:`PaperPipeline` on the others (``fallback_model_``, else None), and the retina's maps
    are read off it.  The submission delegates ``predict`` to ``fallback_model_`` when set."""

    def _fit_fallback(self, obs, own_forms: tuple[str, ...]) -> bool:
        """Fit the paper's pipeline where the body's form is not in ``own_forms``; whether it
        was (then ``summary_`` is the pipeline's, with ``"model": FALLBACK``)."""
        self.fallback_model_ = None
        if sensorimotor_form(obs.description) in own_forms:
            return False
        self.fallback_model_ = PaperPipeline(seed=self.seed, k_max=self.k_max,
                                             n_contingencies=self.n_contingencies).fit(obs)
        self.summary_ = dict(self.fallback_model_.summary_)
        return True

    def visual_field_map(self) -> np.ndarray:
        """The fallback pipeline's visual-field map (retina with fields)."""
        return self._fallback_map("visual_field_map")

    def pixel_map(self) -> np.ndarray:
        """The fallback pipeline's pixel map (retina with a hidden body)."""
        return self._fallback_map("pixel_map")

    def _fallback_map(self, what: str) -> np.ndarray:
        if getattr(self, "fallback_model_", None) is None:
            raise ValueError(f"{type(self).__name__}.{what}: only the retina's fallback "
                             "pipeline has one")
        return getattr(self.fallback_model_, what)()
