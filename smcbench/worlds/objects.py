"""World 2, "discovering objects": a 3x3 sensor moved over a grid of elements holding 3 objects.

Elements have random values; three objects are fixed 18x18 textures.  Each scene (one episode)
places the objects anew (they may overlap; drawing order decides occlusion) and redraws the
background with probability ``p_background``.  The sensor visits the scene's positions in a
random order; the motor command is the displacement between consecutive positions, so every
differential transition ``(S_i, dM -> S_j)`` of a scene can be observed.  An object is a
subgraph of such transitions that stays consistent from scene to scene.

The sensor moves on a lattice (``stride`` elements, by default its own size) and the objects sit
on it, so each object is a mosaic of sensor-sized tiles and two readings never overlap: nothing
in a reading's values says which readings lie next to it (only the moves do).  A share
``shared_tiles`` of each object's tiles comes from a pool that every object holds, each object
in its own arrangement: such a reading alone cannot tell the objects apart, only the
transitions it takes part in can.  ``stride = 1`` and ``shared_tiles = 0`` are the paper's
overlapping sensor over three independent textures.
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
        "grid": 36, "object_size": 9, "min_gap": 3, "train_scenes": 25, "test_scenes": 6,
        "p_background": 0.3, "n_queries": 1000}
    transition_label: ClassVar[str] = ("recurrence frequency of transition $p \\to q$ over "
                                       "scenes (log scale)")
    #: queries asked on each probe scene (see :meth:`queries`)
    queries_per_probe: ClassVar[int] = 100

    grid: int = 63
    n_objects: int = 3
    object_size: int = 18
    sensor_size: int = 3
    #: elements between neighbouring sensor positions (the lattice the sensor and objects sit on)
    stride: int = 3
    #: share of each object's tiles drawn from a pool every object holds (needs a tiled lattice)
    shared_tiles: float = 0.25
    #: grey levels of the elements (0 = continuous values)
    levels: int = 0
    min_gap: int = 3
    p_background: float = 0.05
    train_scenes: int = 300
    test_scenes: int = 100
    #: fraction of positions visited in a test scene (in a probe scene: of its side of the cut)
    test_coverage: float = 0.5
    n_queries: int = 10_000
    query_max_step: int = 6
    #: a train patch enters the outcome alphabet if it is read at this many distinct positions
    #: (an object moves from scene to scene, the background stays where it is)
    vocabulary_min_positions: int = 3
    #: the largest displacement of one motor command; 0 = jump anywhere (visit every position)
    max_step: int = 0
    #: standard deviation of Gaussian noise added to every sensor reading
    noise_sd: float = 0.0
    #: a reading matches an outcome patch within this Euclidean distance (0 = exact identity)
    outcome_tolerance: float = 0.0
    #: the implied predictor's context is the move and the patch read before it, so that a
    #: label gains only what the reading cannot say (which object holds a shared tile); needed
    #: where train moves are dense enough to learn each tile's neighbours (a local walk)
    context_reading: bool = False
    #: queries start only on tiles several objects hold, the readings whose outcome the reading
    #: alone does not give (with ``context_reading`` every other query scores 0 for any label)
    query_shared_starts: bool = False

    def validate(self) -> None:
        s, o, k, st = self.grid, self.object_size, self.sensor_size, self.stride
        checks = [
            ("grid", s >= o + k),
            ("n_objects", 1 <= self.n_objects <= 250),
            ("object_size", o >= self.sensor_size),
            ("sensor_size", k >= 1),
            ("stride", 1 <= st <= k and o % st == 0),
            ("shared_tiles", 0 <= self.shared_tiles <= 1
             and (self.shared_tiles == 0 or (st == k and o % k == 0))),
            ("levels", self.levels == 0 or 2 <= self.levels <= 256),
            ("min_gap", self.min_gap >= 0 and self.n_objects * (o + self.min_gap) <= 2 * s),
            ("p_background", 0 <= self.p_background <= 1),
            ("train_scenes", self.train_scenes >= 1),
            ("test_scenes", self.test_scenes >= 1),
            ("test_coverage", 0 < self.test_coverage < 1),
            ("n_queries", self.n_queries >= 1),
            ("query_max_step", self.query_max_step >= self.sensor_size
             and self.query_max_step % st == 0),
            ("vocabulary_min_positions", self.vocabulary_min_positions >= 2),
            ("max_step", 0 <= self.max_step < self.grid and self.max_step % st == 0),
            ("noise_sd", self.noise_sd >= 0),
            ("outcome_tolerance", self.outcome_tolerance >= 0),
            ("query_shared_starts", not self.query_shared_starts or self.n_shared > 0),
        ]
        for key, ok in checks:
            if not ok:
                raise ValueError(f"parameter {key!r} of world 'objects' is out of range "
                                 f"({key}={getattr(self, key)!r})")

    @property
    def side(self) -> int:
        """Number of sensor positions along one axis (the lattice of ``stride`` elements)."""
        return (self.grid - self.sensor_size) // self.stride + 1

    @property
    def n_tiles(self) -> int:
        """Tiles of one object on a tiled lattice, (object_size / sensor_size) ** 2."""
        return (self.object_size // self.sensor_size) ** 2

    @property
    def n_shared(self) -> int:
        """How many of an object's tiles come from the pool every object holds."""
        return int(round(self.shared_tiles * self.n_tiles)) if self.shared_tiles > 0 else 0

    def split_size(self, split: str) -> int:
        return self.train_scenes if split == "train" else self.test_scenes

    # -- generation ----------------------------------------------------------------------------
    def elements(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """Fresh random element values, uniform in [0, 1) (the sensor quantises what it reads)."""
        return rng.random(shape).astype(np.float32)

    def quantise(self, values: np.ndarray) -> np.ndarray:
        """What the sensor reads of element values: the centre of their grey level (of
        ``levels``), as float32; with a continuous sensor (``levels = 0``) the values themselves."""
        if self.levels == 0:
            return np.asarray(values, np.float32)
        level = np.clip(np.floor(np.asarray(values) * self.levels), 0, self.levels - 1)
        return ((level + 0.5) / self.levels).astype(np.float32)

    def setup(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """The objects' textures and the initial background, shared by both splits.

        On a tiled lattice ``n_shared`` tiles of every object are the pool's, each object
        holding every pool tile once at its own random place; the object's other tiles are its
        own.
        """
        o, k = self.object_size, self.sensor_size
        textures = self.elements(rng, (self.n_objects, o, o))
        if self.n_shared:
            per = o // k
            pool = self.elements(rng, (self.n_shared, k, k))
            slots = rng.permuted(np.tile(np.arange(self.n_tiles), (self.n_objects, 1)),
                                 axis=1)[:, :self.n_shared]           # (n_objects, n_shared)
            tiles = textures.reshape(self.n_objects, per, k, per, k).transpose(0, 1, 3, 2, 4)
            tiles = tiles.reshape(self.n_objects, self.n_tiles, k, k)
            tiles[np.arange(self.n_objects)[:, None], slots] = pool[None]
            textures = tiles.reshape(self.n_objects, per, per, k, k).transpose(0, 1, 3, 2, 4)
            textures = np.ascontiguousarray(textures.reshape(self.n_objects, o, o))
        return {"textures": textures, "background": self.elements(rng, (self.grid, self.grid))}

    def setup_truth(self, setup: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The objects' textures, logged as ``/truth/setup`` (one row per object, row-major)."""
        return {"textures": np.asarray(setup["textures"], np.float32).reshape(self.n_objects, -1)}

    def _corners(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """Random object corners on the lattice (multiples of ``stride``)."""
        high = (self.grid - self.object_size) // self.stride
        return rng.integers(0, high + 1, shape) * self.stride

    def _first_positions(self, rng: np.random.Generator) -> np.ndarray:
        """Object corners of the first scene: no overlap, at least ``min_gap`` elements apart."""
        for _ in range(10_000):  # rejection sampling; a handful of tries in practice
            pos = self._corners(rng, (self.n_objects, 2))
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
        positions = self._corners(rng, (n_scenes, self.n_objects, 2))
        positions[0] = self._first_positions(rng)
        redraw = rng.random(n_scenes) < self.p_background
        redraw[0] = False
        background_id = np.cumsum(redraw)
        fresh = self.elements(rng, (int(background_id[-1]), s, s))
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
        """All sensor readings of a (S, s, s) grid, at the lattice's positions (y * side + x):
        shape (S, side*side, sensor_size**2)."""
        k, st = self.sensor_size, self.stride
        win = sliding_window_view(grid, (k, k), axis=(1, 2))[:, ::st, ::st]
        return win.reshape(grid.shape[0], self.side * self.side, k * k)

    def rollout(self, setup: Mapping[str, np.ndarray], split: str,
                rng: np.random.Generator) -> Rollout:
        n_scenes = self.split_size(split)
        scene = self.scenes(setup, n_scenes, rng)
        n_pos = self.side * self.side
        n_steps = n_pos if split == "train" else max(2, int(round(self.test_coverage * n_pos)))
        if self.max_step > 0:
            order = LocalWalk(self.max_step // self.stride).trajectory(n_scenes, n_steps,
                                                                       self.side, rng)
        else:
            order = Tour().trajectory(n_scenes, n_pos, rng)[:, :n_steps]
        return self.observe(scene, order, 0, rng)

    def observe(self, scene: Mapping[str, np.ndarray], order: np.ndarray, first: int,
                rng: np.random.Generator) -> Rollout:
        """The rollout of scenes visited at lattice positions ``order`` (n_scenes, n_steps),
        episode ids from ``first``."""
        n_scenes, n_per = order.shape
        rows = np.arange(n_scenes)[:, None]
        raw = self.patches(scene["values"])[rows, order].reshape(-1, self.sensor_size ** 2)
        clean = sensor = self.quantise(raw)
        if self.noise_sd > 0:       # noise on the element's value, before the sensor quantises it
            sensor = self.quantise(raw + rng.normal(0.0, self.noise_sd, raw.shape))
        elements = self.patches(scene["owner"])[rows, order].reshape(-1, self.sensor_size ** 2)
        xy = self.stride * np.stack([order % self.side, order // self.side],
                                    axis=-1).astype(np.float64)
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
        """Train patches read at ``vocabulary_min_positions`` or more distinct sensor positions.

        Each scene places the objects anew while a background stays where it is until it is
        redrawn, so a patch seen at several positions is an object's; counting positions, not
        the share of scenes a patch appears in, keeps every object tile when each scene is
        explored only in part (a local walk sees a given tile in a minority of scenes; only the
        pool tiles every object holds would pass a share-of-scenes rule).  Computed from
        observations only (patch values and motor positions), so methods could derive it
        themselves.  With sensor noise the simulator's noiseless readings are used, and the
        alphabet holds the clean patches.
        """
        sensor = train.truth.get("clean_sensor", train.obs["sensor"])
        motor = np.asarray(train.obs["motor"], np.int64)
        position = motor[:, 1] * self.grid + motor[:, 0]
        uniq, inverse = np.unique(_rows_as_void(sensor), return_inverse=True)
        inverse = inverse.ravel().astype(np.int64)
        pairs = np.unique(inverse * self.grid ** 2 + position)
        n_positions = np.bincount(pairs // self.grid ** 2, minlength=len(uniq))
        keep = n_positions >= self.vocabulary_min_positions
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
        ``dM`` (whole lattice steps, ``sensor_size`` to ``query_max_step`` elements along the
        larger axis) onto a patch none of whose elements the scene showed and that lies on the
        same object (its outcome is in the train vocabulary): nothing observed holds the
        answer, and the background's smoothness does not give it either; what moving over
        that object shows is the object's contingency.  The outcome is the index of the patch in the train
        vocabulary (``len(vocabulary)``, "novel", stays in the alphabet but is never the answer).
        """
        vocab = self.vocabulary(train)
        per = self.queries_per_probe
        n_probe = -(-self.n_queries // per)
        first = int(test.obs["episode"].max()) + 1
        probe, values, seen, near = self.probe_scenes(setup, first, n_probe, rng)
        probe.episode_truth["background"] += int(test.episode_truth["background"].max()) + 1
        probe.truth["background"] += int(test.episode_truth["background"].max()) + 1
        side, k, st = self.side, self.sensor_size, self.stride
        cell = probe.obs["motor"].astype(np.int64) // st          # lattice coordinates
        local_ep = probe.obs["episode"] - first
        # shown[e, y, x]: some element of the patch at lattice position (x, y) was shown in e
        shown = sliding_window_view(seen, (k, k), axis=(1, 2)).any(axis=(3, 4))[:, ::st, ::st]
        # moves (in lattice steps) that leave the start's elements and stay within reach
        n_try, lo, hi = 32, -(-k // st), self.query_max_step // st
        # starts: steps near the cut that read an object's patch (one of the outcomes)
        clean = probe.truth.get("clean_sensor", probe.obs["sensor"])
        near &= _lookup(vocab, clean) < len(vocab)
        if self.query_shared_starts:
            shared = self.shared_patches(setup)
            near &= _lookup(shared, clean) < len(shared)
        if not near.any():
            raise ValueError("world 'objects': no probe step reads an object near the cut; "
                             "parameter 'grid' is too small for the objects (or 'n_queries' too "
                             f"few probes), grid={self.grid}, object_size={self.object_size}")
        n_cand = 2 * n_probe * per                     # more than enough: the first n_queries
        start = rng.choice(np.nonzero(near)[0], (n_cand, n_try))
        delta = rng.integers(-hi, hi + 1, (n_cand, n_try, 2))
        dest = cell[start] + delta
        inside = np.all((dest >= 0) & (dest < side), axis=2)
        size = np.abs(delta).max(axis=2)
        dx, dy = np.clip(dest[..., 0], 0, side - 1), np.clip(dest[..., 1], 0, side - 1)
        ok = inside & (size >= lo) & ~shown[local_ep[start], dy, dx]
        # only destinations on an object's patch: "novel" (background, edges) would be answered
        # by the scene's smoothness (a seen background patch near the destination) alone
        dest_patch = self.quantise(self.patches(values)[local_ep[start], dy * side + dx])
        outcome = _lookup(vocab, dest_patch.reshape(-1, k * k)).reshape(ok.shape)
        # ... and on the start's own object: the query asks what moving over the object shows
        owner = self.patches(probe.episode_truth["owner"].reshape(-1, self.grid, self.grid))
        dest_owner = owner[local_ep[start], dy * side + dx]             # (n_cand, n_try, k*k)
        same = np.all(dest_owner == probe.truth["patch"][start][..., None], axis=2)
        ok &= (outcome < len(vocab)) & same
        has = ok.any(axis=1)
        pick = np.argmax(ok, axis=1)
        rows = np.nonzero(has)[0][: self.n_queries]
        step, delta = start[rows, pick[rows]], delta[rows, pick[rows]]
        order = np.argsort(step, kind="stable")
        step, delta = step[order], delta[order]
        answer = outcome[rows, pick[rows]][order]
        inputs = {"step": (test.n_steps + step).astype(np.int64),
                  "target": (st * delta).astype(np.float64), "outcomes": vocab}
        return QuerySet(inputs=inputs, answers={"outcome": answer}, probe=probe)

    def shared_patches(self, setup: Mapping[str, np.ndarray]) -> np.ndarray:
        """The readings (noiseless) of the tiles that more than one object holds: the pool's."""
        o = self.object_size
        table, offsets = self.object_patches(
            self.quantise(np.asarray(setup["textures"], np.float32).reshape(-1, o, o)))
        return table[(offsets[:, :, 0] >= 0).sum(axis=1) > 1]

    def probe_scenes(self, setup: Mapping[str, np.ndarray], first: int, n_probe: int,
                     rng: np.random.Generator
                     ) -> tuple[Rollout, np.ndarray, np.ndarray, np.ndarray]:
        """Probe scenes (ids from ``first``): their rollout, element values (S, grid, grid),
        which elements the visits showed (S, grid, grid), and which steps lie within a query's
        reach of the cut (positions and the cut in lattice steps).

        Each scene has its own fresh background and fresh object positions; its visits are a
        random ``test_coverage`` of the positions on one side of a random cut (the motor jumps
        among them, or walks with ``max_step`` folded into that side).
        """
        side, k, st = self.side, self.sensor_size, self.stride
        fresh = dict(setup, background=self.elements(rng, (self.grid, self.grid)))
        scene = replace(self, p_background=1.0).scenes(fresh, n_probe, rng)
        # the cut: axis 0 (x) or 1 (y), keep the side below (flip) or above it
        axis = rng.integers(0, 2, n_probe)
        flip = rng.random(n_probe) < 0.5
        cut = rng.integers(side // 4, side - side // 4, n_probe)      # positions kept: < cut
        n_steps = max(2, int(round(self.test_coverage * (side // 2) * side)))
        if self.max_step > 0:
            along = LocalWalk(self.max_step // st).trajectory(n_probe, n_steps, side, rng)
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
                seen[e, st * y.ravel() + i, st * x.ravel() + j] = True
        # a destination beyond the cut shows no seen element from lattice step cut - 1 + ceil(k/st)
        reach = -(-k // st) - 1 - self.query_max_step // st
        near = (np.where(flip[:, None], side - 1 - a, a) >= cut[:, None] + reach).ravel()
        return probe, scene["values"], seen, near

    def description(self) -> dict[str, Any]:
        return {
            "world": self.name,
            "motor_names": ["x", "y"],
            "motor_low": [0, 0],
            "motor_high": [self.stride * (self.side - 1)] * 2,
            "sensor_names": [f"e{i}" for i in range(self.sensor_size ** 2)],
            "sensor_dtype": "float32",
            "commands": f"integer displacements (dx, dy) between sensor positions, in elements "
                        f"(multiples of {self.stride})",
            "query": "index in `outcomes` (train vocabulary) of the patch read after moving by "
                     "`target` onto a patch of the object under the sensor (len(outcomes), a "
                     "novel patch, is in "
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
        """"Which patch of this object after moving by dM from here?" from where the same move,
        observed on train from the same contingency and landing on an object (as every query
        does), led (context: the move; a move seen rarely backs off to the contingency's own
        outcomes).

        With ``context_reading`` the context is the move and the start's patch (its index in
        the alphabet, ``len(vocab)`` for any other reading).  A walk that repeats each small
        move from each tile many times lets the finest labelling, one group per tile, predict
        every outcome exactly on a move-only context, so there a label that says where on an
        object the sensor is beats the one that says which object it is.  Given the reading,
        a label adds only what the reading cannot say: which object holds a tile the objects
        share; a label that is a function of the reading gains nothing."""
        i, j = train.transitions()
        size = np.abs(train.command[j]).max(axis=1)
        keep = (size >= self.sensor_size) & (size <= self.query_max_step)
        i, j = i[keep], j[keep]
        vocab = queries.alphabet["outcomes"]
        outcome = outcome_index(vocab, train.sensor[j], self.outcome_tolerance)
        lab = np.asarray(outputs["labels_train"])
        onto = outcome < len(vocab)          # as the queries: moves that land on an object
        i, j, outcome = i[onto], j[onto], outcome[onto]
        train_ctx, query_ctx = self.move_context(train.command[j]), self.move_context(queries.target)
        if self.context_reading:
            n_moves = (2 * self.query_max_step + 1) ** 2
            train_ctx = train_ctx + n_moves * outcome_index(vocab, train.sensor[i],
                                                            self.outcome_tolerance)
            query_ctx = query_ctx + n_moves * outcome_index(vocab, test.sensor[queries.step],
                                                            self.outcome_tolerance)
        return implied_log_proba(
            lab[i], train_ctx, outcome, np.asarray(outputs["labels_test"])[queries.step],
            query_ctx, answers, queries.n_outcomes, alpha, info, backoff=True)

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
        at = (test.motor[queries.step] + queries.target).astype(np.int64) // self.stride
        patch = self.quantise(self.patches(grid[np.unique(ep)]))     # only the probed scenes
        local = np.searchsorted(np.unique(ep), ep)
        outcome = _lookup(queries.alphabet["outcomes"],
                          patch[local, at[:, 1] * self.side + at[:, 0]])
        n_out = queries.n_outcomes
        lp = np.full((len(outcome), n_out), np.log(SIMULATOR_FLOOR / n_out))
        lp[np.arange(len(outcome)), outcome] = np.log(1.0 - SIMULATOR_FLOOR + SIMULATOR_FLOOR / n_out)
        return lp

    def single_reading_bound(self, setup_truth: Mapping[str, np.ndarray], obs,
                             truth: Mapping[str, np.ndarray]) -> np.ndarray:
        """Each step's most probable contingency given its own reading and position alone.

        A reading is matched to the objects' patches (exactly, or with a noisy sensor to the
        nearest within ``outcome_tolerance``); no match is the background (0).  A patch an
        object holds at offset r can be read at position p only if the object's corner p - r
        lies on the grid; among the objects that hold the patch there, the one whose steps are
        the most frequent in the split wins (its prior, occlusion included).  A pool tile
        interior to every object it is in stays ambiguous: no single reading resolves it.
        """
        o = self.object_size
        table, offsets = self.object_patches(
            self.quantise(np.asarray(setup_truth["textures"], np.float32).reshape(-1, o, o)))
        sensor = np.asarray(obs.sensor).reshape(len(obs.sensor), -1)
        row = outcome_index(table, sensor, self.outcome_tolerance)       # len(table): none
        label = np.asarray(truth[self.truth_label], np.int64)
        prior = np.bincount(label[label > 0], minlength=self.n_objects + 1)[1:] + 1e-3
        corner = np.asarray(obs.motor, np.int64)[:, None, :] - offsets[np.minimum(row, len(table) - 1)]
        high = self.grid - self.object_size
        fits = np.all((corner >= 0) & (corner <= high), axis=2) & (row < len(table))[:, None]
        holds = offsets[np.minimum(row, len(table) - 1), :, 0] >= 0
        score = np.where(fits & holds, prior[None, :], 0.0)
        score = np.where(fits.any(axis=1, keepdims=True), score,
                         np.where(holds, prior[None, :], 0.0))   # off-grid: the prior alone
        return np.where(row < len(table), score.argmax(axis=1) + 1, 0).astype(np.int64)

    def object_patches(self, textures: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(patches, offsets): every distinct reading of the objects' textures at lattice
        offsets, and where each object holds it, offsets[i, k] = (x, y) in elements, or -1 when
        object k does not hold patch i (a patch repeated within one object keeps one offset)."""
        k, st = self.sensor_size, self.stride
        win = sliding_window_view(textures, (k, k), axis=(1, 2))[:, ::st, ::st]
        n_obj, ny, nx = win.shape[:3]
        flat = win.reshape(n_obj * ny * nx, k * k)
        uniq, first, inv = np.unique(_rows_as_void(flat), return_index=True, return_inverse=True)
        obj, yy, xx = np.unravel_index(np.arange(len(flat)), (n_obj, ny, nx))
        offsets = np.full((len(uniq), n_obj, 2), -1, np.int64)
        offsets[inv.ravel(), obj] = np.column_stack([xx, yy]) * st
        return flat[first], offsets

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
