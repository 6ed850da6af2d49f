"""World 2, "discovering objects": a 3x3 sensor moved over a grid of elements holding 3 objects.

Elements have random values; three objects are fixed 20x20 textures.  Each scene (one episode)
places the objects anew (they may overlap; drawing order decides occlusion) and redraws the
background with probability ``p_background``.  The sensor visits the scene's positions in a
random order; the motor command is the displacement between consecutive positions, so every
differential transition ``(S_i, dM -> S_j)`` of a scene can be observed.  An object is a
subgraph of such transitions that stays consistent from scene to scene.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .. import metrics
from ..predictor import implied_log_proba
from .base import QuerySet, Rollout, ScoredSteps, World, majority_outputs
from .policies import LocalWalk, Tour


@dataclass(frozen=True)
class Objects(World):
    """Parameters of the objects world."""

    name: ClassVar[str] = "objects"
    truth_label: ClassVar[str] = "patch"
    #: most scored steps are background: ARI over all steps rewards telling it from "an object"
    #: without telling the objects apart, so the headline weighs each contingency equally
    headline: ClassVar[str] = "balanced_recovery"
    headline_title: ClassVar[str] = "balanced recovery"
    table_metrics: ClassVar[tuple[tuple[str, str], ...]] = (
        ("balanced min", "min:balanced_recovery"), ("ARI on objects", "ari_objects"),
        ("balanced accuracy", "balanced_accuracy"), ("ARI", "ari"), ("AMI", "ami"))
    required_metrics: ClassVar[tuple[str, ...]] = ("balanced_recovery", "ari_objects",
                                                   "balanced_accuracy", "ari", "ami",
                                                   "nll_nats", "bits_gained", "n_excluded")
    size_unit: ClassVar[str] = "scenes"
    quick_overrides: ClassVar[dict[str, Any]] = {
        "grid": 36, "object_size": 10, "min_gap": 2, "train_scenes": 25, "test_scenes": 6,
        "p_background": 0.3, "n_queries": 1000}
    transition_label: ClassVar[str] = ("recurrence frequency of transition $p \\to q$ over "
                                       "scenes (log scale)")

    grid: int = 64
    n_objects: int = 3
    object_size: int = 20
    sensor_size: int = 3
    min_gap: int = 3
    p_background: float = 0.05
    train_scenes: int = 300
    test_scenes: int = 100
    #: fraction of positions visited in a test scene; queries ask about the unvisited ones
    test_coverage: float = 0.5
    n_queries: int = 10_000
    query_max_step: int = 3
    #: a train patch enters the outcome alphabet if it recurs in this fraction of train scenes
    vocabulary_min_scenes: float = 0.5
    #: the largest displacement of one motor command; 0 = jump anywhere (visit every position)
    max_step: int = 0
    #: standard deviation of Gaussian noise added to every sensor reading
    noise_sd: float = 0.0
    #: a reading matches an outcome patch within this Euclidean distance (0 = exact identity)
    outcome_tolerance: float = 0.0

    def validate(self) -> None:
        s, o = self.grid, self.object_size
        checks = [
            ("grid", s >= o + self.sensor_size),
            ("n_objects", 1 <= self.n_objects <= 250),
            ("object_size", o >= self.sensor_size),
            ("sensor_size", self.sensor_size >= 1),
            ("min_gap", self.min_gap >= 0 and self.n_objects * (o + self.min_gap) <= 2 * s),
            ("p_background", 0 <= self.p_background <= 1),
            ("train_scenes", self.train_scenes >= 1),
            ("test_scenes", self.test_scenes >= 1),
            ("test_coverage", 0 < self.test_coverage < 1),
            ("n_queries", self.n_queries >= 1),
            ("query_max_step", self.query_max_step >= 1),
            ("vocabulary_min_scenes", 0 < self.vocabulary_min_scenes <= 1),
            ("max_step", 0 <= self.max_step < self.grid),
            ("noise_sd", self.noise_sd >= 0),
            ("outcome_tolerance", self.outcome_tolerance >= 0),
        ]
        for key, ok in checks:
            if not ok:
                raise ValueError(f"parameter {key!r} of world 'objects' is out of range "
                                 f"({key}={getattr(self, key)!r})")

    @property
    def side(self) -> int:
        """Number of sensor positions along one axis."""
        return self.grid - self.sensor_size + 1

    def split_size(self, split: str) -> int:
        return self.train_scenes if split == "train" else self.test_scenes

    # -- generation ----------------------------------------------------------------------------
    def setup(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """The objects' textures and the initial background, shared by both splits."""
        o = self.object_size
        return {
            "textures": rng.random((self.n_objects, o, o)).astype(np.float32),
            "background": rng.random((self.grid, self.grid)).astype(np.float32),
        }

    def _first_positions(self, rng: np.random.Generator) -> np.ndarray:
        """Object corners of the first scene: no overlap, at least ``min_gap`` elements apart."""
        high = self.grid - self.object_size
        for _ in range(10_000):  # rejection sampling; a handful of tries in practice
            pos = rng.integers(0, high + 1, (self.n_objects, 2))
            gap = np.abs(pos[:, None, :] - pos[None, :, :]).max(axis=2)
            np.fill_diagonal(gap, self.grid)
            if (gap >= self.object_size + self.min_gap).all():
                return pos
        raise ValueError("parameter 'min_gap' of world 'objects': cannot place the objects "
                         "apart in the first scene")

    def scenes(self, setup: Mapping[str, np.ndarray], n_scenes: int,
               rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Draw the scenes of a split: element values, object map, positions, background ids."""
        s, o = self.grid, self.object_size
        positions = rng.integers(0, s - o + 1, (n_scenes, self.n_objects, 2))
        positions[0] = self._first_positions(rng)
        redraw = rng.random(n_scenes) < self.p_background
        redraw[0] = False
        background_id = np.cumsum(redraw)
        fresh = rng.random((int(background_id[-1]), s, s)).astype(np.float32)
        backgrounds = np.concatenate([setup["background"][None], fresh])
        values = backgrounds[background_id]                       # (S, s, s)
        owner = np.zeros((n_scenes, s, s), dtype=np.uint8)        # 0 = background
        rows = np.arange(n_scenes)[:, None, None]
        local = np.arange(o)
        for k in range(self.n_objects):                            # drawing order = occlusion
            ys = positions[:, k, 1, None, None] + local[None, :, None]
            xs = positions[:, k, 0, None, None] + local[None, None, :]
            values[rows, ys, xs] = setup["textures"][k]
            owner[rows, ys, xs] = k + 1
        return {"values": values, "owner": owner, "positions": positions,
                "background": background_id.astype(np.int64)}

    def patches(self, grid: np.ndarray) -> np.ndarray:
        """All sensor readings of a (S, s, s) grid: shape (S, side*side, sensor_size**2)."""
        k = self.sensor_size
        win = sliding_window_view(grid, (k, k), axis=(1, 2))      # (S, side, side, k, k)
        return win.reshape(grid.shape[0], self.side * self.side, k * k)

    def rollout(self, setup: Mapping[str, np.ndarray], split: str,
                rng: np.random.Generator) -> Rollout:
        n_scenes = self.split_size(split)
        scene = self.scenes(setup, n_scenes, rng)
        n_pos = self.side * self.side
        n_steps = n_pos if split == "train" else max(2, int(round(self.test_coverage * n_pos)))
        if self.max_step > 0:
            order = LocalWalk(self.max_step).trajectory(n_scenes, n_steps, self.side, rng)
        else:
            order = Tour().trajectory(n_scenes, n_pos, rng)[:, :n_steps]
        n_per = order.shape[1]
        rows = np.arange(n_scenes)[:, None]
        clean = self.patches(scene["values"])[rows, order].reshape(-1, self.sensor_size ** 2)
        sensor = clean
        if self.noise_sd > 0:
            sensor = (clean + rng.normal(0.0, self.noise_sd, clean.shape)).astype(np.float32)
        elements = self.patches(scene["owner"])[rows, order].reshape(-1, self.sensor_size ** 2)
        xy = np.stack([order % self.side, order // self.side], axis=-1).astype(np.float64)
        command = np.diff(xy, axis=1, prepend=xy[:, :1])
        centre = elements[:, (self.sensor_size ** 2) // 2]
        pure = (elements == elements[:, :1]).all(axis=1)
        obs = {
            "t": np.tile(np.arange(n_per, dtype=np.int64), n_scenes),
            "episode": np.repeat(np.arange(n_scenes, dtype=np.int64), n_per),
            "motor": xy.reshape(-1, 2),
            "command": command.reshape(-1, 2),
            "sensor": sensor,
        }
        truth = {
            "scene": obs["episode"].copy(),
            "background": np.repeat(scene["background"], n_per),
            "elements": elements,
            "centre": centre,
            # the object under the whole patch (0 = background), -1 where the patch straddles
            "patch": np.where(pure, elements[:, 0].astype(np.int64), -1),
        }
        if self.noise_sd > 0:
            truth["clean_sensor"] = clean
        episode_truth = {"positions": scene["positions"].reshape(n_scenes, -1).astype(np.int64),
                         "background": scene["background"],
                         "grid": scene["values"].reshape(n_scenes, -1),
                         "owner": scene["owner"].reshape(n_scenes, -1)}
        return Rollout(obs=obs, truth=truth, episode_truth=episode_truth)

    def vocabulary(self, train: Rollout) -> np.ndarray:
        """Train patches that recur in at least ``vocabulary_min_scenes`` of the train scenes.

        Computed from observations only (patch values and episode ids), so methods could derive
        it themselves; in practice these are the objects' inner patches.  With sensor noise the
        simulator's noiseless readings are used, and the alphabet holds the clean patches.
        """
        sensor = train.truth.get("clean_sensor", train.obs["sensor"])
        episode = train.obs["episode"]
        uniq, inverse = np.unique(_rows_as_void(sensor), return_inverse=True)
        pairs = np.unique(inverse.astype(np.int64) * (episode.max() + 1) + episode)
        n_scenes = np.bincount(pairs // (episode.max() + 1), minlength=len(uniq))
        keep = n_scenes >= self.vocabulary_min_scenes * (episode.max() + 1)
        first = np.zeros(len(uniq), dtype=np.int64)
        first[inverse[::-1]] = np.arange(len(inverse))[::-1]     # first occurrence of each patch
        return sensor[np.sort(first[keep])]

    def queries(self, setup: Mapping[str, np.ndarray], train: Rollout, test: Rollout,
                rng: np.random.Generator) -> QuerySet:
        """"What will I sense after moving by dM?" towards positions the test scene never visited.

        The outcome is the index of the patch in the train vocabulary, or ``len(vocabulary)``
        ("novel").  Destinations are unvisited, so no test observation holds the answer.
        """
        vocab = self.vocabulary(train)
        n_scenes = self.test_scenes
        n_pos, side = self.side * self.side, self.side
        values = test.episode_truth["grid"].reshape(n_scenes, self.grid, self.grid)
        visited = np.zeros((n_scenes, n_pos), dtype=bool)
        pos_idx = (test.obs["motor"][:, 1] * side + test.obs["motor"][:, 0]).astype(np.int64)
        visited[test.obs["episode"], pos_idx] = True
        n_try = 32
        step = rng.integers(0, test.n_steps, (self.n_queries, n_try))
        m = self.query_max_step
        delta = rng.integers(-m, m + 1, (self.n_queries, n_try, 2))
        dest = test.obs["motor"][step].astype(np.int64) + delta
        inside = np.all((dest >= 0) & (dest < side), axis=2) & np.any(delta != 0, axis=2)
        dest_idx = np.clip(dest[..., 1], 0, side - 1) * side + np.clip(dest[..., 0], 0, side - 1)
        ep = test.obs["episode"][step]
        ok = inside & ~visited[ep, dest_idx]
        has = ok.any(axis=1)
        pick = np.argmax(ok, axis=1)
        rows = np.nonzero(has)[0]
        step, delta = step[rows, pick[rows]], delta[rows, pick[rows]]
        ep, dest_idx = ep[rows, pick[rows]], dest_idx[rows, pick[rows]]
        order = np.argsort(step, kind="stable")
        step, delta, ep, dest_idx = step[order], delta[order], ep[order], dest_idx[order]
        outcome_patch = self.patches(values)[ep, dest_idx]
        outcome = _lookup(vocab, outcome_patch)
        inputs = {"step": step.astype(np.int64), "target": delta.astype(np.float64),
                  "outcomes": vocab}
        return QuerySet(inputs=inputs, answers={"outcome": outcome})

    def description(self) -> dict[str, Any]:
        return {
            "world": self.name,
            "motor_names": ["x", "y"],
            "motor_low": [0, 0], "motor_high": [self.side - 1, self.side - 1],
            "sensor_names": [f"e{i}" for i in range(self.sensor_size ** 2)],
            "sensor_dtype": "float32",
            "commands": "integer displacements (dx, dy) between sensor positions",
            "query": "index in `outcomes` (train vocabulary) of the patch read after moving by "
                     "`target`, or len(outcomes) for a novel patch",
        }

    @property
    def n_contingencies(self) -> int:
        return self.n_objects + 1


    # -- evaluation ----------------------------------------------------------------------------
    def scored_steps(self, test_truth: Mapping[str, np.ndarray]) -> ScoredSteps:
        """The steps whose whole patch lies on one object or on the background; a patch
        straddling an edge belongs to no single contingency (label -1) and is excluded."""
        lab = np.asarray(test_truth[self.truth_label])
        mask = lab >= 0
        return ScoredSteps(mask, lab[mask], int((~mask).sum()))

    def recovery_metrics(self, truth: np.ndarray, labels: np.ndarray) -> dict[str, Any]:
        """The class-balanced score on the pure patches (:func:`metrics.balanced_recovery`, the
        background being label 0): the mean of ARI on object steps and the chance-corrected
        matched balanced accuracy of background and objects."""
        return metrics.balanced_recovery(truth, labels, background=0)

    def implied_log_proba(self, train, test, outputs: Mapping[str, np.ndarray], queries,
                          answers: np.ndarray, alpha: float | str,
                          info: dict | None = None) -> np.ndarray:
        """"What after moving by dM from here?" from where the observed small train moves (no
        larger than the queries') from the same contingency led: onto its patches, or off it."""
        i, j = train.transitions()
        small = np.abs(train.command[j]).max(axis=1) <= self.query_max_step
        i, j = i[small], j[small]
        return implied_log_proba(
            np.asarray(outputs["labels_train"])[i], np.zeros(len(i), np.int64),
            outcome_index(queries.alphabet["outcomes"], train.sensor[j], self.outcome_tolerance),
            np.asarray(outputs["labels_test"])[queries.step], np.zeros(len(queries), np.int64),
            answers, queries.n_outcomes, alpha, info)

    def state_majority_outputs(self, train, test, train_truth: Mapping[str, np.ndarray],
                               seed: int) -> dict[str, np.ndarray]:
        """Majority truth label of each patch seen in the train split (matched exactly or, with
        a noisy sensor, to the nearest train reading within ``outcome_tolerance``)."""
        ref = train.sensor
        states = [nearest_state(ref, o.sensor, self.outcome_tolerance) for o in (train, test)]
        return majority_outputs(*states, np.asarray(train_truth[self.truth_label]), len(ref))


def outcome_index(vocab: np.ndarray, sensor: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
    """Index of each reading's patch in the query alphabet ``vocab``, or ``len(vocab)`` (novel).

    ``tolerance`` > 0 matches the nearest alphabet patch within that Euclidean distance (noisy
    sensors); 0 means exact identity.
    """
    if tolerance <= 0 or len(vocab) == 0:
        return _lookup(vocab, sensor)
    from scipy.spatial import cKDTree
    _, idx = cKDTree(vocab.astype(np.float64)).query(sensor.astype(np.float64),
                                                     distance_upper_bound=tolerance)
    return np.minimum(idx, len(vocab)).astype(np.int64)


def nearest_state(reference: np.ndarray, sensor: np.ndarray, tolerance: float) -> np.ndarray:
    """The discrete state of each reading among the ``reference`` patches (exact identity, or
    the nearest reference row within ``tolerance``), else -1."""
    if tolerance <= 0:
        from ..states import PatchStates
        return PatchStates().fit(reference).transform(sensor)
    from scipy.spatial import cKDTree
    dist, idx = cKDTree(reference.astype(np.float64)).query(sensor.astype(np.float64),
                                                            distance_upper_bound=tolerance)
    return np.where(np.isfinite(dist), idx, -1).astype(np.int64)


def _rows_as_void(a: np.ndarray) -> np.ndarray:
    """View each row of a 2-D array as one opaque scalar, for exact row identity."""
    a = np.ascontiguousarray(a)
    return a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).ravel()


def _lookup(vocab: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Index of each row in ``vocab`` (exact match), or ``len(vocab)`` if absent."""
    v, r = _rows_as_void(vocab.astype(rows.dtype)), _rows_as_void(rows)
    order = np.argsort(v)
    pos = np.searchsorted(v[order], r)
    pos = np.clip(pos, 0, max(len(v) - 1, 0))
    found = (len(v) > 0) & (v[order][pos] == r) if len(v) else np.zeros(len(r), bool)
    return np.where(found, order[pos], len(vocab)).astype(np.int64)
