"""The paper's pipeline shared by the three baselines: states, graph, partition, labels.

Everything here uses only smcbench's public toolkit (:mod:`smcbench.graph`,
:mod:`smcbench.partition`) and the observations a method receives, exactly as a user's method
would.  A baseline is this pipeline plus one partition rule (:meth:`Pipeline._partition`).  The
pipeline follows the form of the agent's body as its description states it
(:func:`sensorimotor_form`), not the world's name, so a new world of a known form runs as is:

* continuous motor, no command set (the wall) — k-means states of standardised (sensor, motor) (K = 430, as in the paper), transition
  counts of consecutive steps, ``T`` row-normalised, affinity ``(T + T^T) / 2``.
* discrete moves, patch readings (the objects) — exact patch states of the first scene (optionally the paper's salient 10 %), and the
  recurrence frequency, over scenes, of each of its differential transitions (all displacements:
  small ones alone fragment the graph); states never seen in the first scene go to the least
  recurrent subgraph (the first scene's background, the paper's "weakly predictable" one).
* a camera of receptive fields with a saccade set (the retina) — the paper skips the subgraph step: the K = 10 codebook shared by the fields, then the
  visual-field map read off the predictability of field pairs per saccade.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from smcbench import graph
from smcbench.states import (KMeansStates, PatchStates, encode_fields, field_codebook,
                             sensorimotor_features, sensorimotor_form)


FORMS = ("continuous", "patches", "fields")


class Pipeline:
    """Base class: constructor stores hyper-parameters; ``fit`` learns attributes ending in ``_``."""

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None,
                 n_states: int = 430, salient: float = 1.0, n_codes: int = 10):
        self.seed = seed
        self.n_contingencies = n_contingencies
        self.n_states = n_states
        self.salient = salient
        self.n_codes = n_codes

    # -- the rule that differs between baselines -----------------------------------------------
    def _partition(self, affinity: sp.csr_matrix, transitions: sp.csr_matrix) -> np.ndarray:
        raise NotImplementedError

    # -- protocol ---------------------------------------------------------------------------------
    def fit(self, obs) -> "Pipeline":
        self.world_ = obs.description.get("world", "")
        self.form_ = sensorimotor_form(obs.description)
        if not isinstance(self.n_states, int) or self.n_states < 2:
            raise ValueError(f"n_states must be an integer >= 2, got {self.n_states!r}")
        self.stage_seconds_: dict[str, float] = {}
        self._clock = time.process_time()
        getattr(self, f"_fit_{self.form_}")(obs)
        self.summary_ = {"n_states": int(len(self.partition_)),
                         "n_subgraphs": int(self.partition_.max()) + 1}
        for name in ("k_", "inflation_", "resolution_", "states_cached_"):
            if hasattr(self, name):
                self.summary_[name.rstrip("_")] = getattr(self, name)
        return self

    def predict(self, obs) -> np.ndarray:
        if self.form_ == "continuous":
            states = self.states_model_.transform(sensorimotor_features(obs))
            return graph.labels_from_partition(states, self.partition_, self.fallback_)
        if self.form_ == "patches":
            states = self.states_model_.transform(obs.sensor)
            return graph.labels_from_partition(states, self.partition_, self.fallback_)
        return np.zeros(len(obs), dtype=np.int64)

    def visual_field_map(self) -> np.ndarray:
        return self.visual_field_map_

    def _stage(self, name: str) -> None:
        """Close the fit stage ``name`` (CPU seconds since the previous one), for the profile."""
        now = time.process_time()
        self.stage_seconds_[name] = now - self._clock
        self._clock = now

    # -- forms ------------------------------------------------------------------------------------
    def _fit_continuous(self, obs) -> None:
        model = KMeansStates(self.n_states, seed=self.seed).fit(sensorimotor_features(obs))
        self.states_cached_ = model.cached_       # read from the evaluator's precomputed store
        self._stage("states")
        counts = graph.transition_counts(model.states_, obs.episode, self.n_states)
        self.transition_matrix_ = graph.row_normalize(counts)
        self.affinity_ = graph.symmetrize(self.transition_matrix_)
        self.states_model_ = model
        self._stage("graph")
        self.partition_ = self._partition(self.affinity_, self.transition_matrix_)
        self._stage("partition")
        sizes = np.bincount(self.partition_[model.states_])
        self.fallback_ = int(sizes.argmax())

    def _fit_patches(self, obs) -> None:
        first = obs.episode == obs.episode[0]
        model = PatchStates(salient=self.salient).fit(obs.sensor[first])
        states = model.transform(obs.sensor)
        self._stage("states")
        recur, presence = graph.recurrence_counts(states, obs.motor, obs.episode, model.n_states)
        n_scenes = np.unique(obs.episode).size
        self.transition_matrix_ = (recur / n_scenes).tocsr()   # per-scene recurrence frequency
        self.affinity_ = graph.symmetrize(self.transition_matrix_)
        self.states_model_ = model
        self._stage("graph")
        self.partition_ = self._partition(self.affinity_, self.transition_matrix_)
        self._stage("partition")
        # unseen readings (new backgrounds, straddling patches) join the least recurrent subgraph
        k = int(self.partition_.max()) + 1
        mean_presence = np.bincount(self.partition_, weights=presence, minlength=k) / \
            np.maximum(np.bincount(self.partition_, minlength=k), 1)
        self.fallback_ = int(mean_presence.argmin())

    def _fit_fields(self, obs) -> None:
        commands = np.asarray(obs.description["commands"])
        self.codebook_ = field_codebook(obs, self.n_codes, seed=self.seed)
        codes = encode_fields(obs, self.codebook_)
        i, j = obs.transitions()
        sacc = np.all(obs.command[j][:, None, :] == commands[None], axis=2).argmax(axis=1)
        pairs = np.stack([codes[i], codes[j]], axis=1)           # (n, 2, n_fields)
        self.visual_field_map_, self.field_information_ = graph.visual_field_map(
            pairs, sacc, len(commands))
        self.partition_ = np.zeros(1, np.int64)
        self.fallback_ = 0
