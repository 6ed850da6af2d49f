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
* pixels and command ids only (the retina with a hidden body) — the paper's idea at pixel level:
  sensors whose values predict each other across a saccade see the same scene point.  Per
  command id, the correlation over train transitions of every sensor before with every sensor
  after; each sensor after takes the best-correlated sensor before as its source (the pixel
  map) where that correlation is nearer to a perfect copy (1) than to what two different scene
  points reach, else -1.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from smcbench import graph
from smcbench.states import KMeansStates, PatchStates, encode_fields, field_codebook, sensorimotor_features


FORMS = ("continuous", "patches", "fields", "pixels")


def sensorimotor_form(description: dict) -> str:
    """The body's form: ``"fields"`` (receptive fields listed), ``"pixels"`` (a count of
    command ids and of pixels, nothing of their geometry), ``"continuous"`` (no discrete
    command set), else ``"patches"`` (discrete displacements between sensor positions)."""
    if description.get("fields") is not None:
        return "fields"
    if description.get("commands") is None and description.get("n_commands") is not None:
        return "pixels"
    if description.get("commands") is None:
        return "continuous"
    return "patches"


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
        getattr(self, f"_fit_{self.form_}")(obs)
        self.summary_ = {"n_states": int(len(self.partition_)),
                         "n_subgraphs": int(self.partition_.max()) + 1}
        for name in ("k_", "inflation_", "resolution_"):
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

    def pixel_map(self) -> np.ndarray:
        return self.pixel_map_

    # -- forms ------------------------------------------------------------------------------------
    def _fit_continuous(self, obs) -> None:
        model = KMeansStates(self.n_states, seed=self.seed).fit(sensorimotor_features(obs))
        counts = graph.transition_counts(model.states_, obs.episode, self.n_states)
        self.transition_matrix_ = graph.row_normalize(counts)
        self.affinity_ = graph.symmetrize(self.transition_matrix_)
        self.states_model_ = model
        self.partition_ = self._partition(self.affinity_, self.transition_matrix_)
        sizes = np.bincount(self.partition_[model.states_])
        self.fallback_ = int(sizes.argmax())

    def _fit_patches(self, obs) -> None:
        first = obs.episode == obs.episode[0]
        model = PatchStates(salient=self.salient).fit(obs.sensor[first])
        states = model.transform(obs.sensor)
        recur, presence = graph.recurrence_counts(states, obs.motor, obs.episode, model.n_states)
        n_scenes = np.unique(obs.episode).size
        self.transition_matrix_ = (recur / n_scenes).tocsr()   # per-scene recurrence frequency
        self.affinity_ = graph.symmetrize(self.transition_matrix_)
        self.states_model_ = model
        self.partition_ = self._partition(self.affinity_, self.transition_matrix_)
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

    def _fit_pixels(self, obs) -> None:
        n_commands = int(obs.description["n_commands"])
        ids = np.asarray(obs.command)[:, 0].astype(np.int64)
        from threadpoolctl import threadpool_limits
        with threadpool_limits(1):      # small products: one thread is faster on a shared machine
            self.pixel_map_, self.pixel_threshold_ = pixel_source_map(
                obs.sensor, ids, *obs.transitions(), n_commands)
        self.partition_ = np.zeros(1, np.int64)
        self.fallback_ = 0


def standardized(x: np.ndarray) -> np.ndarray:
    """Columns of ``x`` with mean 0 and variance 1 (constant columns stay 0)."""
    x = np.asarray(x, np.float64)
    sd = x.std(axis=0)
    return (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


def pixel_source_map(sensor: np.ndarray, ids: np.ndarray, before: np.ndarray, after: np.ndarray,
                     n_commands: int) -> tuple[np.ndarray, float]:
    """(pixel map (n_commands, n_pixels), threshold): per command id, each sensor's source.

    ``corr[q][p, a]`` is the correlation over the transitions (``before`` -> ``after`` steps)
    of command q between sensor a before and sensor p after; p's source is its best a.  A
    source is kept where its correlation exceeds the threshold, halfway between a perfect copy
    (1) and the highest correlation of two different sensors of one reading (what two
    different scene points reach), both measured on the same observations; a sensor whose
    best source does not reach it gets -1.
    """
    z = standardized(sensor)
    same_time = z.T @ z / len(z)
    np.fill_diagonal(same_time, -np.inf)
    threshold = (1.0 + float(same_time.max())) / 2 if len(z) > 1 else 1.0
    out = np.full((n_commands, z.shape[1]), -1, np.int64)
    q_of = ids[after]
    for q in range(n_commands):                 # one (n_pixels x n_pixels) product per command
        sel = q_of == q
        if sel.sum() < 2:
            continue
        a, b = standardized(sensor[before[sel]]), standardized(sensor[after[sel]])
        corr = b.T @ a / sel.sum()
        best = corr.argmax(axis=1)
        out[q] = np.where(corr[np.arange(len(best)), best] > threshold, best, -1)
    return out, threshold
