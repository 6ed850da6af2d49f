"""The paper's states and transition graph, for a submission that partitions that graph.

This file is copied, byte for byte, into each graph submission's folder (``infomap``, ``pcca``,
``sr``): the evaluator hashes a method's file and its ``_*.py`` siblings, so a submission folder
must hold all of its code (a test keeps the copies identical).  It uses only the public toolkit
(:mod:`smcbench.states`, :mod:`smcbench.graph`) and follows the form of the agent's body as its
description states it, exactly as the paper's baselines do:

* continuous motor, no command set (the wall) — k-means states of standardised (sensor, motor)
  (K = 430, as in the paper) and the row-normalised counts of consecutive steps, ``T``;
* discrete moves, patch readings (the objects) — exact patch states of the first scene and the
  recurrence frequency, over scenes, of its differential transitions; states never seen in the
  first scene go to the least recurrent group (the first scene's background).  Where the walk
  explores a scene only in part, the next scenes are added as references
  (:func:`reference_scenes`): the states are their patches and their recurrence counts are
  summed.  Where no
  reading of a later scene equals a first-scene patch exactly (sensor noise), a patch state is
  instead a first-scene patch up to the noise (:class:`TolerantPatchStates`);
* receptive fields with a saccade set (the retina) — no state graph: the toolkit's visual-field
  map from a K = 10 codebook shared by the fields, and one contingency;
* pixels and command ids only (the retina with a hidden body) — no state graph either: per
  command id, each sensor after a saccade takes as its source the sensor before it that it
  correlates with best, where that correlation is nearer a perfect copy than two different scene
  points reach (the paper's baselines do the same), and one contingency.

A subclass supplies :meth:`GraphPipeline.partition`, one group id per state of ``T``.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

import smcbench
from smcbench import graph
from smcbench.states import (KMeansStates, PatchStates, encode_fields, field_codebook,
                             sensorimotor_features, sensorimotor_form)


def saccade_ids(obs: smcbench.Observations, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, int]:
    """The saccade of each transition ``i -> j`` as an index into the description's command
    list (commands given as vectors), or the command itself where commands are ids."""
    listed = obs.description.get("commands")
    command = obs.command[j].reshape(len(j), -1)
    listed_arr = np.asarray(listed) if isinstance(listed, (list, tuple)) else None
    if listed_arr is not None and listed_arr.ndim == 2 and listed_arr.shape[1] == command.shape[1]:
        ids = np.all(command[:, None, :] == listed_arr[None], axis=2).argmax(axis=1)
        return ids.astype(np.int64), len(listed_arr)
    ids = command[:, 0].astype(np.int64)
    n = len(listed_arr) if listed_arr is not None else int(ids.max()) + 1
    return ids, n


class GraphPipeline:
    """States, ``T``, a partition of the states, labels per step.

    ``fit`` learns ``transition_matrix_`` (continuous form: row-stochastic; patches: per-scene
    recurrence frequency, not row-stochastic), ``partition_`` and ``summary_``.
    """

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None,
                 n_states: int = 430, salient: float = 1.0, n_codes: int = 10,
                 coverage: float = 0.95, max_references: int = 20):
        if not isinstance(n_states, int) or n_states < 2:
            raise ValueError(f"n_states must be an integer >= 2, got {n_states!r}")
        if n_contingencies is not None and (not isinstance(n_contingencies, int) or n_contingencies < 1):
            raise ValueError(f"n_contingencies must be a positive integer or None, got {n_contingencies!r}")
        self.seed = seed
        self.n_contingencies = n_contingencies
        self.n_states = n_states
        self.salient = salient
        self.n_codes = n_codes
        if not (isinstance(coverage, (int, float)) and 0 < coverage <= 1):
            raise ValueError(f"coverage must be a number in (0, 1], got {coverage!r}")
        if not (isinstance(max_references, int) and max_references >= 1):
            raise ValueError(f"max_references must be an integer >= 1, got {max_references!r}")
        self.coverage = float(coverage)
        self.max_references = max_references

    # -- the rule that differs between submissions --------------------------------------------------
    def partition(self, transitions: sp.csr_matrix) -> np.ndarray:
        """One group id (0..k-1) per state of the transition matrix; set ``self.info_``."""
        raise NotImplementedError(f"{type(self).__name__} must define partition()")

    # -- protocol -----------------------------------------------------------------------------------
    def fit(self, obs: smcbench.Observations) -> "GraphPipeline":
        """Discretise the train split, build ``T`` and partition its states."""
        self.form_ = sensorimotor_form(obs.description)
        self.info_: dict = {}
        if self.form_ == "continuous":
            self._fit_continuous(obs)
        elif self.form_ == "patches":
            self._fit_patches(obs)
        elif self.form_ == "fields":
            self._fit_fields(obs)
        else:
            self._fit_pixels(obs)
        self.summary_ = {"n_states": int(len(self.partition_)),
                         "n_subgraphs": int(self.partition_.max()) + 1, **self.info_}
        if self.form_ == "patches":
            self.summary_["patch_radius"] = self.patch_radius_
            self.summary_["n_reference_scenes"] = self.n_references_
        return self

    def predict(self, obs: smcbench.Observations) -> np.ndarray:
        """The group of each step's state (unseen states: the fallback group)."""
        if self.form_ == "continuous":
            states = self.states_model_.transform(sensorimotor_features(obs))
        elif self.form_ == "patches":
            states = self.states_model_.transform(obs.sensor)
        else:
            return np.zeros(len(obs), dtype=np.int64)
        return graph.labels_from_partition(states, self.partition_, self.fallback_)

    def visual_field_map(self) -> np.ndarray:
        """The toolkit's visual-field map (retina with fields only)."""
        return self.visual_field_map_

    def pixel_map(self) -> np.ndarray:
        """Each sensor's source per command id (retina with pixels only)."""
        return self.pixel_map_

    # -- forms --------------------------------------------------------------------------------------
    def _fit_continuous(self, obs: smcbench.Observations) -> None:
        model = KMeansStates(self.n_states, seed=self.seed).fit(sensorimotor_features(obs))
        counts = graph.transition_counts(model.states_, obs.episode, self.n_states)
        self.transition_matrix_ = graph.row_normalize(counts)
        self.states_model_ = model
        self.partition_ = np.asarray(self.partition(self.transition_matrix_), dtype=np.int64)
        self.fallback_ = int(np.bincount(self.partition_[model.states_]).argmax())

    def _fit_patches(self, obs: smcbench.Observations) -> None:
        episode = np.asarray(obs.episode)
        model = TolerantPatchStates(self.seed).fit(obs.sensor, episode)
        self.patch_radius_ = float(model.radius_)
        refs = [episode[0]]
        if model.radius_ == 0.0:                # exact readings: the paper's states
            d = obs.description
            refs = reference_scenes(obs.motor, episode, d["motor_low"], d["motor_high"],
                                    self.coverage, self.max_references)
            model = PatchStates(salient=self.salient).fit(obs.sensor[np.isin(episode, refs)])
        states = model.transform(obs.sensor)
        recur = sum(graph.recurrence_counts(states, obs.motor, episode, model.n_states,
                                            reference=int(r))[0] for r in refs)
        seen = np.unique(np.column_stack([states, episode])[states >= 0], axis=0)
        presence = np.bincount(seen[:, 0], minlength=model.n_states)
        n_scenes = np.unique(episode).size
        self.n_references_ = len(refs)
        self.transition_matrix_ = (recur / n_scenes).tocsr()
        self.states_model_ = model
        self.partition_ = np.asarray(self.partition(self.transition_matrix_), dtype=np.int64)
        k = int(self.partition_.max()) + 1
        mean_presence = np.bincount(self.partition_, weights=presence, minlength=k) / \
            np.maximum(np.bincount(self.partition_, minlength=k), 1)
        self.fallback_ = int(mean_presence.argmin())

    def _fit_fields(self, obs: smcbench.Observations) -> None:
        self.codebook_ = field_codebook(obs, self.n_codes, seed=self.seed)
        codes = encode_fields(obs, self.codebook_)
        i, j = obs.transitions()
        sacc, n_saccades = saccade_ids(obs, i, j)
        pairs = np.stack([codes[i], codes[j]], axis=1)
        self.visual_field_map_, self.field_information_ = graph.visual_field_map(pairs, sacc, n_saccades)
        self.partition_ = np.zeros(1, np.int64)
        self.fallback_ = 0

    def _fit_pixels(self, obs: smcbench.Observations) -> None:
        ids = np.asarray(obs.command)[:, 0].astype(np.int64)
        self.pixel_map_ = pixel_source_map(obs.sensor, ids, *obs.transitions(),
                                           int(obs.description["n_commands"]))
        self.partition_ = np.zeros(1, np.int64)
        self.fallback_ = 0


def reference_scenes(motor: np.ndarray, episode: np.ndarray, low, high, coverage: float,
                     most: int) -> list:
    """The first train scenes to take as references: as many as make a patch of a recurring
    object seen in at least one of them with probability ``coverage``, if each scene's walk
    visits the fraction ``f`` of the sensor positions that the first scene's walk visits
    (``n = log(1 - coverage) / log(1 - f)``, 1 when the walk covers the scene; at most
    ``most``).  A local walk explores a scene only in part, and the patches of one scene then
    leave most of an object without a state."""
    first = episode == episode[0]
    grid = int(np.prod(np.asarray(high, np.int64) - np.asarray(low, np.int64) + 1))
    seen = np.unique(np.asarray(motor)[first].reshape(int(first.sum()), -1), axis=0)
    f = min(len(seen) / max(grid, 1), 1.0)
    n = 1 if f >= coverage else int(np.ceil(np.log(1 - coverage) / np.log(1 - f)))
    order = episode[np.sort(np.unique(episode, return_index=True)[1])]
    return list(order[:max(1, min(n, most))])


class TolerantPatchStates:
    """Patch states that survive sensor noise: a state is a first-scene patch up to the noise.

    An object seen again in a later scene shows the patches it showed in the first, each
    reading moved by the noise; a patch that is new is far from every first-scene patch.  So
    the distances from later-scene readings (a seeded sample of ``sample``) to their nearest
    first-scene patch fall in two modes, and ``fit`` puts ``radius_`` at the threshold that
    best separates them in log distance (Otsu's between-class variance).  Where some later
    readings equal a first-scene patch exactly, readings recur without noise and ``radius_``
    is 0 (exact identity is then the right state: the caller uses the exact patch states).
    First-scene patches within ``radius_`` of each other are one state (connected
    components); ``transform`` gives a reading the state of its nearest first-scene patch
    within ``radius_``, else -1.  Nothing here reads a label.
    """

    def __init__(self, seed: int = 0, sample: int = 50_000):
        self.seed = seed
        self.sample = sample

    def fit(self, sensor: np.ndarray, episode: np.ndarray) -> "TolerantPatchStates":
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree
        first = episode == episode[0]
        patches = np.unique(np.asarray(sensor[first], np.float64).reshape(int(first.sum()), -1),
                            axis=0)
        later = np.flatnonzero(~first)
        rng = np.random.default_rng(self.seed)
        if len(later) > self.sample:
            later = np.sort(rng.choice(later, self.sample, replace=False))
        self.tree_ = cKDTree(patches)
        d = self.tree_.query(np.asarray(sensor[later], np.float64).reshape(len(later), -1))[0]
        self.radius_ = 0.0 if (len(d) == 0 or np.any(d == 0)) else otsu_threshold(d)
        pairs = self.tree_.query_pairs(self.radius_, output_type="ndarray") \
            if self.radius_ > 0 else np.zeros((0, 2), np.int64)
        link = sp.csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                             shape=(len(patches), len(patches)))
        self.n_states, comp = connected_components(link, directed=False)
        self.patch_state_ = comp.astype(np.int64)
        return self

    def transform(self, sensor: np.ndarray) -> np.ndarray:
        """State of each reading: its nearest first-scene patch within ``radius_``, else -1."""
        x = np.asarray(sensor, np.float64).reshape(len(sensor), -1)
        dist, idx = self.tree_.query(x, distance_upper_bound=self.radius_)
        near = np.isfinite(dist)
        return np.where(near, self.patch_state_[np.minimum(idx, len(self.patch_state_) - 1)],
                        -1).astype(np.int64)


def otsu_threshold(d: np.ndarray) -> float:
    """The distance that splits positive distances ``d`` into two classes of log distance with
    the largest between-class variance (Otsu), halfway (geometrically) between the classes."""
    z = np.sort(np.log(np.asarray(d, np.float64)))
    n = len(z)
    if n < 2 or z[0] == z[-1]:
        return float(np.exp(z[-1])) if n else 0.0
    c = np.cumsum(z)
    k = np.arange(1, n)                          # the lower class: the k smallest
    m0, m1 = c[:-1] / k, (c[-1] - c[:-1]) / (n - k)
    best = int(np.argmax(k * (n - k) * (m0 - m1) ** 2))
    return float(np.exp((z[best] + z[best + 1]) / 2))


def standardized(x: np.ndarray) -> np.ndarray:
    """Columns of ``x`` with mean 0 and variance 1 (constant columns stay 0)."""
    x = np.asarray(x, np.float64)
    sd = x.std(axis=0)
    return (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


def pixel_source_map(sensor: np.ndarray, ids: np.ndarray, before: np.ndarray, after: np.ndarray,
                     n_commands: int) -> np.ndarray:
    """Per command id (rows), each sensor's best-correlated source sensor before the saccade,
    or -1 where that correlation is below halfway between 1 and the highest correlation of
    two different sensors of one reading."""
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
    return out
