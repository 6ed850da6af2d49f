"""World 2, "discovering objects": a 3x3 sensor moved over a grid of elements holding 3 objects.

Elements have random values; three objects are fixed 20x20 textures.  Each scene (one episode)
places the objects anew (they may overlap; drawing order decides occlusion) and redraws the
background with probability ``p_background``.  The sensor visits the scene's positions in a
random order; the motor command is the displacement between consecutive positions, so every
differential transition ``(S_i, dM -> S_j)`` of a scene can be observed.  An object is a
subgraph of such transitions that stays consistent from scene to scene.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar, Mapping

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .. import metrics
from ..predictor import implied_log_proba
from .base import QuerySet, Rollout, ScoredSteps, World, majority_outputs
from .policies import LocalWalk, Tour, fold

#: the probability mass the noiseless simulator leaves to all outcomes together (never log 0)
SIMULATOR_FLOOR = 1e-9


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
    #: queries asked on each probe scene (see :meth:`queries`)
    queries_per_probe: ClassVar[int] = 100

    grid: int = 64
    n_objects: int = 3
    object_size: int = 20
    sensor_size: int = 3
    min_gap: int = 3
    p_background: float = 0.05
    train_scenes: int = 300
    test_scenes: int = 100
    #: fraction of positions visited in a test scene (in a probe scene: of its side of the cut)
    test_coverage: float = 0.5
    n_queries: int = 10_000
    query_max_step: int = 6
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
            ("query_max_step", self.query_max_step >= self.sensor_size),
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
        return self.observe(scene, order, 0, rng)

    def observe(self, scene: Mapping[str, np.ndarray], order: np.ndarray, first: int,
                rng: np.random.Generator) -> Rollout:
        """The rollout of scenes visited at positions ``order`` (n_scenes, n_steps), episode
        ids from ``first``."""
        n_scenes, n_per = order.shape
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
            "episode": np.repeat(np.arange(first, first + n_scenes, dtype=np.int64), n_per),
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
        """"What will I sense after moving by dM?", asked on probe scenes, towards elements the
        scene never showed.

        A probe scene places the objects anew on a fresh background (a scene no other episode
        shows) and is explored only on one side of a random cut (a half-plane of positions,
        ``test_coverage`` of them visited).  A query starts from a visited step that reads a
        patch of an object (one of the outcomes: a method can see that) and moves by
        ``dM`` (``sensor_size`` to ``query_max_step`` elements along the larger axis) onto a
        patch none of whose elements the scene showed and that lies on an object (its outcome
        is in the train vocabulary): nothing observed holds the answer, and the background's
        smoothness does not give it either.  The outcome is the index of the patch in the train
        vocabulary (``len(vocabulary)``, "novel", stays in the alphabet but is never the answer).
        """
        vocab = self.vocabulary(train)
        per = self.queries_per_probe
        n_probe = -(-self.n_queries // per)
        first = int(test.obs["episode"].max()) + 1
        probe, values, seen, near = self.probe_scenes(setup, first, n_probe, rng)
        probe.episode_truth["background"] += int(test.episode_truth["background"].max()) + 1
        probe.truth["background"] += int(test.episode_truth["background"].max()) + 1
        side, k = self.side, self.sensor_size
        motor = probe.obs["motor"].astype(np.int64)
        local_ep = probe.obs["episode"] - first
        # shown[e, y, x]: some element of the patch with corner (x, y) was shown in scene e
        shown = sliding_window_view(seen, (k, k), axis=(1, 2)).any(axis=(3, 4))
        n_try, lo, hi = 32, self.sensor_size, self.query_max_step
        # starts: steps near the cut that read an object's patch (one of the outcomes)
        clean = probe.truth.get("clean_sensor", probe.obs["sensor"])
        near &= _lookup(vocab, clean) < len(vocab)
        n_cand = 2 * n_probe * per                     # more than enough: the first n_queries
        start = rng.choice(np.nonzero(near)[0], (n_cand, n_try))
        delta = rng.integers(-hi, hi + 1, (n_cand, n_try, 2))
        dest = motor[start] + delta
        inside = np.all((dest >= 0) & (dest < side), axis=2)
        size = np.abs(delta).max(axis=2)
        dx, dy = np.clip(dest[..., 0], 0, side - 1), np.clip(dest[..., 1], 0, side - 1)
        ok = inside & (size >= lo) & ~shown[local_ep[start], dy, dx]
        # only destinations on an object's patch: "novel" (background, edges) would be answered
        # by the scene's smoothness (a seen background patch near the destination) alone
        outcome = _lookup(vocab, self.patches(values)[local_ep[start], dy * side + dx]
                          .reshape(-1, k * k)).reshape(ok.shape)
        ok &= outcome < len(vocab)
        has = ok.any(axis=1)
        pick = np.argmax(ok, axis=1)
        rows = np.nonzero(has)[0][: self.n_queries]
        step, delta = start[rows, pick[rows]], delta[rows, pick[rows]]
        order = np.argsort(step, kind="stable")
        step, delta = step[order], delta[order]
        answer = outcome[rows, pick[rows]][order]
        inputs = {"step": (test.n_steps + step).astype(np.int64),
                  "target": delta.astype(np.float64), "outcomes": vocab}
        return QuerySet(inputs=inputs, answers={"outcome": answer}, probe=probe)

    def probe_scenes(self, setup: Mapping[str, np.ndarray], first: int, n_probe: int,
                     rng: np.random.Generator
                     ) -> tuple[Rollout, np.ndarray, np.ndarray, np.ndarray]:
        """Probe scenes (ids from ``first``): their rollout, element values (S, grid, grid),
        which elements the visits showed (S, grid, grid), and which steps lie within a query's
        reach of the cut.

        Each scene has its own fresh background and fresh object positions; its visits are a
        random ``test_coverage`` of the positions on one side of a random cut (the motor jumps
        among them, or walks with ``max_step`` folded into that side).
        """
        side, k = self.side, self.sensor_size
        fresh = dict(setup, background=rng.random((self.grid, self.grid)).astype(np.float32))
        scene = replace(self, p_background=1.0).scenes(fresh, n_probe, rng)
        # the cut: axis 0 (x) or 1 (y), keep the side below (flip) or above it
        axis = rng.integers(0, 2, n_probe)
        flip = rng.random(n_probe) < 0.5
        cut = rng.integers(side // 4, side - side // 4, n_probe)      # positions kept: < cut
        n_steps = max(2, int(round(self.test_coverage * (side // 4) * side)))
        if self.max_step > 0:
            along = LocalWalk(self.max_step).trajectory(n_probe, n_steps, side, rng)
            a, b = along % side, along // side
            a = fold(a, 0, cut[:, None] - 1).astype(np.int64)
        else:
            a = (rng.random((n_probe, n_steps)) * cut[:, None]).astype(np.int64)
            b = rng.integers(0, side, (n_probe, n_steps))
        a = np.where(flip[:, None], side - 1 - a, a)
        x, y = np.where(axis[:, None] == 0, a, b), np.where(axis[:, None] == 0, b, a)
        probe = self.observe(scene, y * side + x, first, rng)
        seen = np.zeros((n_probe, self.grid, self.grid), bool)
        e = np.repeat(np.arange(n_probe), n_steps)
        for i in range(k):                                   # the sensor's k x k elements
            for j in range(k):
                seen[e, y.ravel() + i, x.ravel() + j] = True
        near = (np.where(flip[:, None], side - 1 - a, a) >= cut[:, None] + k - 1
                - self.query_max_step).ravel()
        return probe, scene["values"], seen, near

    def description(self) -> dict[str, Any]:
        return {
            "world": self.name,
            "motor_names": ["x", "y"],
            "motor_low": [0, 0], "motor_high": [self.side - 1, self.side - 1],
            "sensor_names": [f"e{i}" for i in range(self.sensor_size ** 2)],
            "sensor_dtype": "float32",
            "commands": "integer displacements (dx, dy) between sensor positions",
            "query": "index in `outcomes` (train vocabulary) of the patch read after moving by "
                     "`target` onto a patch of an object (len(outcomes), a novel patch, is in "
                     "the alphabet but never the answer)",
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
        """"Which object patch after moving by dM from here?" from where the same move, observed
        on train from the same contingency and landing on an object (as every query does), led
        (context: the move; a move seen rarely backs off to the contingency's own outcomes)."""
        i, j = train.transitions()
        size = np.abs(train.command[j]).max(axis=1)
        keep = (size >= self.sensor_size) & (size <= self.query_max_step)
        i, j = i[keep], j[keep]
        vocab = queries.alphabet["outcomes"]
        outcome = outcome_index(vocab, train.sensor[j], self.outcome_tolerance)
        onto = outcome < len(vocab)          # as the queries: moves that land on an object
        i, j, outcome = i[onto], j[onto], outcome[onto]
        return implied_log_proba(
            np.asarray(outputs["labels_train"])[i], self.move_context(train.command[j]), outcome,
            np.asarray(outputs["labels_test"])[queries.step], self.move_context(queries.target),
            answers, queries.n_outcomes, alpha, info, backoff=True)

    def move_context(self, move: np.ndarray) -> np.ndarray:
        """The implied predictor's context of a displacement (dx, dy) with both components in
        [-query_max_step, query_max_step]: its index in that square."""
        m = self.query_max_step
        d = np.asarray(move).reshape(-1, 2).astype(np.int64) + m
        return d[:, 0] * (2 * m + 1) + d[:, 1]

    def simulator_log_proba(self, setup_truth: Mapping[str, np.ndarray], queries, test,
                            test_truth) -> np.ndarray:
        """The patch at each destination of its scene, exactly (the outcome is the noiseless
        patch, so the simulator is a point mass, floored at :data:`SIMULATOR_FLOOR`)."""
        grid = np.asarray(test_truth.episodes["grid"]).reshape(-1, self.grid, self.grid)
        first = int(np.asarray(test.episode).min())
        ep = np.asarray(test.episode)[queries.step] - first
        at = (test.motor[queries.step] + queries.target).astype(np.int64)
        patch = self.patches(grid[np.unique(ep)])        # only the probed scenes
        local = np.searchsorted(np.unique(ep), ep)
        outcome = _lookup(queries.alphabet["outcomes"], patch[local, at[:, 1] * self.side + at[:, 0]])
        n_out = queries.n_outcomes
        lp = np.full((len(outcome), n_out), np.log(SIMULATOR_FLOOR / n_out))
        lp[np.arange(len(outcome)), outcome] = np.log(1.0 - SIMULATOR_FLOOR + SIMULATOR_FLOOR / n_out)
        return lp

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
