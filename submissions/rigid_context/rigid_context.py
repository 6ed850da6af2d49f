"""Rigid scene context: each step labelled by the readings that move rigidly with it in its scene.

The paper defines an object as a subgraph of differential transitions ``(S_i, dM -> S_j)`` that
stays consistent from scene to scene, and its pipeline partitions the *states* of that graph:
every reading gets its state's group.  A reading that several objects hold (a tile of a pool
they share) then belongs to one group only, whatever object it sits on, and no labelling of
single readings does better than the single-reading bound.  The transitions themselves say
more: in one scene, a step and its neighbours at displacement ``d`` form the pairs
``(S_i, S_j, d)``; a pair that recurs in many train scenes is part of a rigid body (the
objects keep their shape wherever they are put; a fixed background keeps its place), a pair
that does not is a coincidence of placement.  So:

1. **States and partition** (the paper's pipeline, ``_pipeline.py``): exact patch states (or
   patch states up to the noise) and the NJW spectral partition of their recurrence graph;
   k = ``n_contingencies``, or the eigengap in the unknown-k track.
2. **Rigid pairs** (train split): for every displacement ``d`` within ``radius`` lattice steps,
   the fraction of train scenes in which each state pair ``(S_i, S_j)`` is seen at ``d``; a
   pair is rigid where that fraction reaches ``min_recurrence``.
3. **Labels** (any split, each scene on its own): the steps of a scene are linked where their
   pair is rigid; each step starts with its state's group and takes, ``n_rounds`` times, the
   group most of its rigid neighbours hold (its own group counts ``self_weight``).  A pool
   reading surrounded by one object's readings takes that object's group.

Only the lattice (the command's step, from the train commands) and the motor range of the
description are used; no label, no test truth.  Other bodies (wall, retina) fall back to the
paper's pipeline unchanged, and the ``summary_`` says so (``"model": FALLBACK``): those
records are the paper's pipeline's numbers, not this method's.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

import smcbench
from smcbench import graph, partition

from ._pipeline import GraphPipeline

#: the ``summary_["model"]`` of a run on a body without patches: the paper's pipeline ran
FALLBACK = "paper pipeline (fallback)"


def lattice_positions(obs: smcbench.Observations, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Each step's sensor position in lattice units, and the lattice's size per axis."""
    low = np.asarray(obs.description["motor_low"], np.float64)
    high = np.asarray(obs.description["motor_high"], np.float64)
    motor = np.asarray(obs.motor, np.float64).reshape(len(obs), -1)
    q = np.rint((motor - low) / stride).astype(np.int64)
    side = (np.rint((high - low) / stride).astype(np.int64) + 1)
    if q.shape[1] != 2 or np.any(q < 0) or np.any(q >= side):
        raise ValueError("RigidContext needs a 2-D motor position inside motor_low..motor_high")
    return q, side


def displaced_pairs(q: np.ndarray, episode: np.ndarray, side: np.ndarray, radius: int):
    """Per displacement ``(dx, dy)`` with ``0 < max(|dx|, |dy|) <= radius``: the step pairs
    ``(i, j)`` of one episode with ``q[j] - q[i] == (dx, dy)`` (a step per position and
    episode: the last visit of a position is kept)."""
    _, ep = np.unique(episode, return_inverse=True)
    grid = np.full((int(ep.max()) + 1 if len(ep) else 0, side[0], side[1]), -1, np.int64)
    grid[ep, q[:, 0], q[:, 1]] = np.arange(len(q))
    for dx in range(-radius, radius + 1):
        for dy in range(-radius, radius + 1):
            if dx == 0 and dy == 0:
                continue
            a = grid[:, max(0, -dx):side[0] - max(0, dx), max(0, -dy):side[1] - max(0, dy)]
            b = grid[:, max(0, dx):side[0] - max(0, -dx), max(0, dy):side[1] - max(0, -dy)]
            ok = (a >= 0) & (b >= 0)
            yield (dx, dy), a[ok], b[ok]


def merge_segments(segments: np.ndarray, links: sp.csr_matrix, k: int | None,
                   threshold: float, ground: float) -> np.ndarray:
    """Group id per segment: segments merged, most rigidly linked pair first.

    ``links`` are the rigid step pairs of the train scenes; two segments of one body are held
    together by many of them, two bodies only by chance.  A segment whose steps hold fewer than
    ``ground`` rigid links each (on average) belongs to no rigid body: all such segments are one
    group, the ground.  The strength of a pair of groups is their links over the geometric mean
    of the links each holds; the strongest pair is merged until ``k`` groups remain or (``k``
    None) no pair is stronger than ``threshold``; where no pair is (known k), the two least rigid
    groups are merged instead."""
    n = int(segments.max()) + 1 if len(segments) else 1
    onehot = sp.csr_matrix((np.ones(len(segments)), (np.arange(len(segments)), segments)),
                           shape=(len(segments), n))
    M = (onehot.T @ links @ onehot).toarray()
    M = M + M.T
    size = np.bincount(segments, minlength=n).astype(np.float64)
    rigidity = M.sum(axis=1) / np.maximum(size, 1)
    group = np.arange(n)
    loose = np.flatnonzero(rigidity < ground)
    if len(loose):
        group[loose] = loose[0]
    while True:
        alive = np.unique(group)
        if len(alive) < 2 or (k is not None and len(alive) <= k):
            break
        idx = np.searchsorted(alive, group)
        C = np.zeros((len(alive), len(alive)))
        np.add.at(C, (idx[:, None], idx[None, :]), M)
        held = C.sum(axis=1)
        S = np.divide(C, np.sqrt(np.outer(held, held)), out=np.zeros_like(C),
                      where=np.outer(held, held) > 0)
        np.fill_diagonal(S, -1.0)
        a, b = np.unravel_index(np.argmax(S), S.shape)
        if S[a, b] <= threshold:
            if k is None:
                break
            r = held / np.maximum(np.bincount(idx, weights=size, minlength=len(alive)), 1)
            a, b = np.argsort(r, kind="stable")[:2]
        group[group == alive[b]] = alive[a]
    return np.unique(group, return_inverse=True)[1].astype(np.int64)


class RigidContext(GraphPipeline):
    """The paper's state partition, then each step relabelled by its rigid neighbours."""

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None, radius: int = 3,
                 min_recurrence: float = 0.1, self_weight: float = 0.5, n_rounds: int = 3,
                 k_max: int = 60, oversegment: int = 3, merge_threshold: float = 0.002,
                 ground_rigidity: float = 0.5, unknown_segments: int = 12,
                 **kwargs):
        super().__init__(seed=seed, n_contingencies=n_contingencies, **kwargs)
        if not (isinstance(radius, int) and radius >= 1):
            raise ValueError(f"radius must be an integer >= 1, got {radius!r}")
        if not 0 < min_recurrence <= 1:
            raise ValueError(f"min_recurrence must be in (0, 1], got {min_recurrence!r}")
        if not (self_weight >= 0 and isinstance(n_rounds, int) and n_rounds >= 0):
            raise ValueError(f"self_weight must be >= 0 and n_rounds an integer >= 0, got "
                             f"{self_weight!r}, {n_rounds!r}")
        self.radius = radius
        self.min_recurrence = float(min_recurrence)
        self.self_weight = float(self_weight)
        self.n_rounds = n_rounds
        self.k_max = k_max
        if not (isinstance(oversegment, int) and oversegment >= 1):
            raise ValueError(f"oversegment must be an integer >= 1, got {oversegment!r}")
        self.oversegment = oversegment
        if not (isinstance(unknown_segments, int) and unknown_segments >= 2):
            raise ValueError(f"unknown_segments must be an integer >= 2, got {unknown_segments!r}")
        self.unknown_segments = unknown_segments
        self.merge_threshold = float(merge_threshold)
        self.ground_rigidity = float(ground_rigidity)

    def partition(self, transitions: sp.csr_matrix) -> np.ndarray:
        """NJW spectral partition of the symmetrised graph (the paper's step)."""
        affinity = graph.symmetrize(transitions)
        k = self.n_contingencies
        if self.form_ == "patches":
            # more segments than bodies: the merge of rigidly linked segments decides the rest
            k = self.unknown_segments if k is None else self.oversegment * k
            k = min(k, affinity.shape[0] - 1)
        elif k is None:
            k = partition.eigengap_k(affinity, min(self.k_max, affinity.shape[0] - 2), self.seed)
        self.info_ = {"n_segments": int(k)}
        return partition.spectral_partition(affinity, int(k), self.seed)

    def fit(self, obs: smcbench.Observations) -> "RigidContext":
        """The pipeline's states and partition, then the train split's rigid pairs."""
        super().fit(obs)
        if self.form_ != "patches":
            self.summary_ = {"model": FALLBACK, **self.summary_}
            return self
        nonzero = np.abs(np.asarray(obs.command, np.float64))
        nonzero = np.rint(nonzero[nonzero > 0]).astype(np.int64)
        self.stride_ = int(np.gcd.reduce(nonzero)) if len(nonzero) else 1
        states = self.states_model_.transform(obs.sensor)
        q, side = lattice_positions(obs, self.stride_)
        n_scenes = np.unique(obs.episode).size
        n = self.states_model_.n_states
        self.rigid_pairs_: dict[tuple[int, int], np.ndarray] = {}
        for d, i, j in displaced_pairs(q, obs.episode, side, self.radius):
            ok = (states[i] >= 0) & (states[j] >= 0)
            key, count = np.unique(states[i][ok] * n + states[j][ok], return_counts=True)
            self.rigid_pairs_[d] = key[count >= self.min_recurrence * n_scenes]
        self.merge_ = np.arange(int(self.partition_.max()) + 1)
        segments, links = self.vote(obs)
        self.merge_ = merge_segments(segments, links, self.n_contingencies, self.merge_threshold,
                                     self.ground_rigidity)
        self.summary_["n_subgraphs"] = int(self.merge_.max()) + 1
        self.summary_["rigid_pairs"] = int(sum(len(v) for v in self.rigid_pairs_.values()))
        self.summary_["lattice_step"] = self.stride_
        return self

    def predict(self, obs: smcbench.Observations) -> np.ndarray:
        """Each step's body: its segment after the votes of its rigid neighbours, merged."""
        if self.form_ != "patches":
            return super().predict(obs)
        segments, _ = self.vote(obs)
        return self.merge_[segments]

    def vote(self, obs: smcbench.Observations) -> tuple[np.ndarray, sp.csr_matrix]:
        """Each step's segment after ``n_rounds`` votes of its rigid neighbours in its scene,
        and the step-to-step rigid links of the split."""
        states = self.states_model_.transform(obs.sensor)
        labels = graph.labels_from_partition(states, self.partition_, self.fallback_)
        m = len(labels)
        q, side = lattice_positions(obs, self.stride_)
        n = self.states_model_.n_states
        rows, cols = [], []
        for d, i, j in displaced_pairs(q, obs.episode, side, self.radius):
            rigid = self.rigid_pairs_.get(d)
            ok = (states[i] >= 0) & (states[j] >= 0)
            i, j = i[ok], j[ok]
            if rigid is None or len(rigid) == 0 or len(i) == 0:
                continue
            key = states[i] * n + states[j]
            at = np.minimum(np.searchsorted(rigid, key), len(rigid) - 1)
            hit = rigid[at] == key
            rows.append(i[hit])
            cols.append(j[hit])
        if not rows:
            return labels, sp.csr_matrix((m, m))
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        links = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(m, m))
        k = int(max(labels.max(), self.partition_.max())) + 1
        own = sp.csr_matrix((np.ones(m), (np.arange(m), labels)), shape=(m, k))
        current, new = own, labels
        for _ in range(self.n_rounds):
            votes = (links @ current + self.self_weight * own).toarray()
            new = votes.argmax(axis=1)
            current = sp.csr_matrix((np.ones(m), (np.arange(m), new)), shape=(m, k))
        return new.astype(np.int64), links
