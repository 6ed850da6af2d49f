"""World 3, "discovering the visual field": a 10x10 camera of 4 receptive fields that saccades.

Scenes are white squares on black (or white noise, the paper's control).  The camera is split
into four 5x5 receptive fields (numbered row-major: 0 top-left, 1 top-right, 2 bottom-left,
3 bottom-right) and moves by one of 8 saccades of ``saccade`` pixels.  After a saccade some
pixels see what another pixel saw before: that analytic map is the structure to discover.

Two settings:

* the paper's (``body_hidden=False``, ``saccade=5``): the description lists the fields' pixels
  and the saccade vectors, ``obs.command`` is the saccade vector and ``obs.motor`` the camera's
  position; a saccade moves exactly one field width, and the structure is the *visual-field
  map* (which field receives which field's content), scored by its accuracy;
* the hidden body (``body_hidden=True``): the description gives counts only (commands, pixels,
  fields, outcomes), ``obs.command`` is the saccade id, the motor column is empty and the
  agent's pixels come in a fixed random order of the instance; the structure is the
  *pixel map* (which pixel before the saccade saw what each pixel sees after it), scored by
  :func:`smcbench.metrics.pixel_map_score` (chance-corrected: a map that says nothing scores 0).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np

from .. import metrics
from ..predictor import implied_log_proba
from .base import QuerySet, Rollout, ScoredSteps, World
from .policies import Saccades

#: The 8 saccade directions (dx, dy), image coordinates (y grows downwards): N, NE, E, SE, S, SW, W, NW.
DIRECTIONS = np.array([(0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1)])
SACCADE_NAMES = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")


@dataclass(frozen=True)
class Retina(World):
    """Parameters of the retina world."""

    name: ClassVar[str] = "retina"
    truth_label: ClassVar[str] = ""
    headline: ClassVar[str] = "pixel_map_score"
    headline_range: ClassVar[tuple[float, float]] = (-1.0, 1.0)
    headline_title: ClassVar[str] = "pixel-map score"
    table_metrics: ClassVar[tuple[tuple[str, str], ...]] = (
        ("leftover predictability (bits)", "env_predictability_bits"),)
    required_metrics: ClassVar[tuple[str, ...]] = ("pixel_map_score", "env_predictability_bits",
                                                   "nll_nats", "bits_gained")
    implied_by: ClassVar[str] = "the visual-field map"
    size_unit: ClassVar[str] = "scenes"
    quick_overrides: ClassVar[dict[str, Any]] = {"train_scenes": 60, "test_scenes": 40,
                                                 "n_queries": 500}

    scene_size: int = 64
    camera: int = 10
    field: int = 5
    saccade: int = 5
    kind: str = "squares"          # "squares" or "noise"
    min_squares: int = 5
    max_squares: int = 15
    min_side: int = 3
    max_side: int = 15
    saccades_per_scene: int = 100
    train_scenes: int = 300
    test_scenes: int = 100
    n_codes: int = 10
    n_queries: int = 20_000
    permute_fields: bool = False   # each field's pixels in a fixed random order of its own
    body_hidden: bool = False      # counts only in the description, saccade ids, shuffled pixels

    def validate(self) -> None:
        checks = [
            ("kind", self.kind in ("squares", "noise")),
            ("camera", self.camera % self.field == 0 and self.camera <= self.scene_size),
            ("field", self.field >= 1),
            ("saccade", 1 <= self.saccade and self.camera + 2 * self.saccade <= self.scene_size),
            ("max_squares", 0 <= self.min_squares <= self.max_squares),
            ("max_side", 1 <= self.min_side <= self.max_side <= self.scene_size),
            ("saccades_per_scene", self.saccades_per_scene >= 1),
            ("train_scenes", self.train_scenes >= 1),
            ("test_scenes", self.test_scenes >= 1),
            ("n_codes", self.n_codes >= 2),
            ("n_queries", self.n_queries >= 1),
        ]
        for key, ok in checks:
            if not ok:
                raise ValueError(f"parameter {key!r} of world 'retina' is out of range "
                                 f"({key}={getattr(self, key)!r})")

    # -- geometry ------------------------------------------------------------------------------
    @property
    def commands(self) -> np.ndarray:
        return DIRECTIONS * self.saccade

    @property
    def n_fields(self) -> int:
        return (self.camera // self.field) ** 2

    @property
    def n_pixels(self) -> int:
        return self.camera * self.camera

    def field_offsets(self) -> np.ndarray:
        """(x, y) of each field's corner inside the camera, row-major."""
        n = self.camera // self.field
        return np.array([(c * self.field, r * self.field) for r in range(n) for c in range(n)])

    def field_pixels(self) -> np.ndarray:
        """(n_fields, field**2) indices of each field's pixels in the row-major camera image."""
        off = self.field_offsets()
        ys = off[:, 1, None, None] + np.arange(self.field)[None, :, None]
        xs = off[:, 0, None, None] + np.arange(self.field)[None, None, :]
        return (ys * self.camera + xs).reshape(self.n_fields, -1)

    def visual_field_map(self) -> np.ndarray:
        """(n_saccades, n_fields): the field whose earlier content field b sees after saccade q.

        -1 where field b looks at pixels no field saw before the saccade.
        """
        off = self.field_offsets()
        source = off[None, :, :] + self.commands[:, None, :]            # (Q, B, 2)
        match = np.all(source[:, :, None, :] == off[None, None, :, :], axis=3)  # (Q, B, A)
        return np.where(match.any(axis=2), match.argmax(axis=2), -1).astype(np.int64)

    def pixel_map(self) -> np.ndarray:
        """(n_saccades, n_pixels), camera order: the pixel that saw, before saccade q, the scene
        point pixel p sees after it; -1 where no pixel did."""
        y, x = np.divmod(np.arange(self.n_pixels), self.camera)
        sx, sy = x[None] + self.commands[:, :1], y[None] + self.commands[:, 1:]
        inside = (sx >= 0) & (sx < self.camera) & (sy >= 0) & (sy < self.camera)
        return np.where(inside, sy * self.camera + sx, -1).astype(np.int64)

    def static_truth(self) -> dict[str, np.ndarray]:
        if self.body_hidden:
            return {"pixel_map": self.pixel_map()}
        return {"visual_field_map": self.visual_field_map()}

    def setup_truth(self, setup: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The agent's pixel order: with a hidden body, ``pixel_source[j]`` is the camera pixel
        (row-major) its sensor j reads (any field permutation included); else, for a naive agent,
        ``field_permutation[b, j]`` is the pixel of field b (row-major within the field) that its
        sensor j of that field reads."""
        if self.body_hidden:
            return {"pixel_source": self.pixel_source(setup)}
        if self.permute_fields:
            return {"field_permutation": np.asarray(setup["field_permutation"])}
        return {}

    # -- the agent's pixel order ---------------------------------------------------------------
    def setup(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """With ``permute_fields``, one fixed random order of the pixels per receptive field;
        with ``body_hidden``, then one fixed random order of all the camera's pixels."""
        out = {}
        if self.permute_fields:
            out["field_permutation"] = np.stack([rng.permutation(self.field ** 2)
                                                 for _ in range(self.n_fields)]).astype(np.int64)
        if self.body_hidden:
            out["pixel_shuffle"] = rng.permutation(self.n_pixels).astype(np.int64)
        return out

    def pixel_source(self, setup: Mapping[str, np.ndarray]) -> np.ndarray:
        """(n_pixels,) the camera pixel (row-major) that the agent's sensor j reads."""
        src = np.arange(self.n_pixels)
        if self.permute_fields:
            pix = self.field_pixels()
            src[pix] = np.take_along_axis(pix, np.asarray(setup["field_permutation"]), axis=1)
        if self.body_hidden:
            src = src[np.asarray(setup["pixel_shuffle"])]
        return src.astype(np.int64)

    def permute(self, images: np.ndarray, perm: np.ndarray) -> np.ndarray:
        """Camera images as the naive agent reads them: sensor j of field b is pixel perm[b, j]."""
        pix = self.field_pixels()
        out = images.copy()
        out[:, pix] = images[:, np.take_along_axis(pix, perm, axis=1)]
        return out

    def unpermute(self, sensor: np.ndarray, perm: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`permute`: readings back in the camera's row-major pixel order."""
        pix = self.field_pixels()
        out = sensor.copy()
        out[:, np.take_along_axis(pix, perm, axis=1)] = sensor[:, pix]
        return out

    @staticmethod
    def to_camera(sensor: np.ndarray, source: np.ndarray) -> np.ndarray:
        """Readings in the agent's order back in the camera's order (``source``: :meth:`pixel_source`)."""
        out = np.empty_like(sensor)
        out[:, source] = sensor
        return out

    @staticmethod
    def map_to_camera(agent_map: np.ndarray, source: np.ndarray) -> np.ndarray:
        """A pixel map in the agent's pixel order, re-indexed in the camera's order."""
        m = np.asarray(agent_map, np.int64)
        out = np.full_like(m, -1)
        out[:, source] = np.where(m >= 0, source[np.maximum(m, 0)], -1)
        return out

    @staticmethod
    def map_to_agent(camera_map: np.ndarray, source: np.ndarray) -> np.ndarray:
        """A pixel map in the camera's order, re-indexed in the agent's order."""
        inverse = np.argsort(source)
        m = np.asarray(camera_map, np.int64)[:, source]
        return np.where(m >= 0, inverse[np.maximum(m, 0)], -1)

    def split_size(self, split: str) -> int:
        return self.train_scenes if split == "train" else self.test_scenes

    # -- generation ----------------------------------------------------------------------------
    def scenes(self, n_scenes: int, rng: np.random.Generator) -> np.ndarray:
        """(S, size, size) uint8 images: white squares on black, or Bernoulli(0.5) noise."""
        s = self.scene_size
        if self.kind == "noise":
            return (rng.random((n_scenes, s, s)) < 0.5).astype(np.uint8)
        m = self.max_squares
        count = rng.integers(self.min_squares, self.max_squares + 1, n_scenes)
        side = rng.integers(self.min_side, self.max_side + 1, (n_scenes, m))
        x0 = np.floor(rng.random((n_scenes, m)) * (s - side + 1)).astype(np.int64)
        y0 = np.floor(rng.random((n_scenes, m)) * (s - side + 1)).astype(np.int64)
        live = np.arange(m)[None, :] < count[:, None]
        grid = np.arange(s)
        in_x = (grid[None, None, :] >= x0[..., None]) & (grid[None, None, :] < (x0 + side)[..., None])
        in_y = (grid[None, None, :] >= y0[..., None]) & (grid[None, None, :] < (y0 + side)[..., None])
        white = np.einsum("sky,skx->syx", (in_y & live[..., None]).astype(np.uint8),
                          in_x.astype(np.uint8)) > 0
        return white.astype(np.uint8)

    def view(self, images: np.ndarray, scene: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Camera images (n, camera**2) of scenes ``scene`` seen from corners ``xy`` (n, 2)."""
        c = np.arange(self.camera)
        ys = xy[:, 1, None, None] + c[None, :, None]
        xs = xy[:, 0, None, None] + c[None, None, :]
        return images[scene[:, None, None], ys, xs].reshape(len(xy), -1)

    def rollout(self, setup: Mapping[str, np.ndarray], split: str,
                rng: np.random.Generator) -> Rollout:
        n_scenes = self.split_size(split)
        images = self.scenes(n_scenes, rng)
        n = self.saccades_per_scene + 1
        high = self.scene_size - self.camera
        pos, cmd = Saccades().trajectory(n_scenes, n, self.commands, np.array([0, 0]),
                                         np.array([high, high]), rng)
        xy = pos.reshape(-1, 2)
        episode = np.repeat(np.arange(n_scenes, dtype=np.int64), n)
        sacc = cmd.reshape(-1).astype(np.int64)
        sensor = self.view(images, episode, xy)
        if self.body_hidden:       # the saccade's id (-1 at a scene's first step), no position
            motor, command = np.zeros((len(xy), 0)), sacc[:, None].astype(np.float64)
            sensor = sensor[:, self.pixel_source(setup)]
        else:
            motor = xy.astype(np.float64)
            command = np.where(sacc[:, None] >= 0, self.commands[np.maximum(sacc, 0)], 0)
            if self.permute_fields:
                sensor = self.permute(sensor, setup["field_permutation"])
        obs = {"t": np.tile(np.arange(n, dtype=np.int64), n_scenes), "episode": episode,
               "motor": motor, "command": command.astype(np.float64), "sensor": sensor}
        truth = {"scene": episode.copy(), "saccade": sacc}
        if self.body_hidden:
            truth["position"] = xy.astype(np.int64)
        episode_truth = {"kind": np.full(n_scenes, 0 if self.kind == "squares" else 1, np.int64),
                         "image": images.reshape(n_scenes, -1)}
        return Rollout(obs=obs, truth=truth, episode_truth=episode_truth)

    def camera_position(self, roll: Rollout) -> np.ndarray:
        """(n_steps, 2) the camera's corner at every step (hidden truth with a hidden body)."""
        return roll.truth["position"] if self.body_hidden else roll.obs["motor"]

    def codebook(self, train: Rollout, rng: np.random.Generator,
                 setup: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """The dataset's fixed K-means codebook of field contents, shared by all fields.

        Fitted on the train split's observations only (every field of every step), in the
        camera's own pixel order (with ``permute_fields`` or a hidden body, the readings are put
        back in order: the outcomes are the world's, whatever order the agent reads its pixels in).
        """
        from sklearn.cluster import KMeans
        from threadpoolctl import threadpool_limits

        sensor = train.obs["sensor"]
        if self.body_hidden:
            sensor = self.to_camera(sensor, self.pixel_source(setup))
        elif self.permute_fields:
            sensor = self.unpermute(sensor, setup["field_permutation"])
        fields = sensor[:, self.field_pixels()].reshape(-1, self.field ** 2)
        seed = int(rng.integers(0, 2**31 - 1))
        with threadpool_limits(1):  # the same floating-point sums whatever the thread settings
            km = KMeans(n_clusters=self.n_codes, n_init=4, random_state=seed).fit(fields.astype(np.float64))
        # rounded, so that a last-bit difference between machines cannot change the dataset
        centres = np.round(km.cluster_centers_, 6)
        # canonical order (by mean brightness, then lexicographic) so codes are reproducible
        order = np.lexsort(tuple(centres.T[::-1]) + (centres.mean(axis=1),))
        return centres[order]

    def encode(self, codebook: np.ndarray, fields: np.ndarray) -> np.ndarray:
        """Nearest code (Euclidean) of each field content (..., field**2)."""
        f = fields.reshape(-1, fields.shape[-1]).astype(np.float64)
        d = (f ** 2).sum(1)[:, None] - 2 * f @ codebook.T + (codebook ** 2).sum(1)[None, :]
        return d.argmin(axis=1).reshape(fields.shape[:-1]).astype(np.int64)

    def queries(self, setup: Mapping[str, np.ndarray], train: Rollout, test: Rollout,
                rng: np.random.Generator) -> QuerySet:
        """"After saccade q, what code will field b hold?", for saccades the agent did not make."""
        code_rng, q_rng = rng.spawn(2)
        codebook = self.codebook(train, code_rng, setup)
        n_q, n_try = self.n_queries, 16
        step = q_rng.integers(0, test.n_steps, n_q)
        target_field = q_rng.integers(0, self.n_fields, n_q)
        sacc = q_rng.integers(0, len(self.commands), (n_q, n_try))
        position = self.camera_position(test)
        xy = position[step].astype(np.int64)
        high = self.scene_size - self.camera
        dest = xy[:, None, :] + self.commands[sacc]
        ok = np.all((dest >= 0) & (dest <= high), axis=2)
        # exclude the saccade actually made next, whose outcome is in the observations
        nxt = np.minimum(step + 1, test.n_steps - 1)
        made = np.where(test.obs["episode"][nxt] == test.obs["episode"][step],
                        test.truth["saccade"][nxt], -1)
        ok &= sacc != made[:, None]
        keep = ok.any(axis=1)
        pick = np.argmax(ok, axis=1)
        rows = np.nonzero(keep)[0]
        step, target_field, sacc = step[rows], target_field[rows], sacc[rows, pick[rows]]
        order = np.lexsort((target_field, sacc, step))
        step, target_field, sacc = step[order], target_field[order], sacc[order]
        images = test.episode_truth["image"].reshape(-1, self.scene_size, self.scene_size)
        after = self.view(images, test.obs["episode"][step], position[step].astype(np.int64)
                          + self.commands[sacc])
        content = after[np.arange(len(step))[:, None], self.field_pixels()[target_field]]
        inputs = {"step": step.astype(np.int64),
                  "target": np.column_stack([sacc, target_field]).astype(np.float64),
                  "codebook": codebook}
        return QuerySet(inputs=inputs, answers={"outcome": self.encode(codebook, content)})

    def description(self) -> dict[str, Any]:
        if self.body_hidden:
            return {
                "world": self.name,
                "motor_names": [],
                "sensor_names": [f"s{j}" for j in range(self.n_pixels)],
                "sensor_dtype": "uint8",
                "n_pixels": self.n_pixels,
                "n_commands": len(self.commands),
                "command": "saccade id in [0, n_commands); -1 at a scene's first step",
                "pixel_order": "unknown: a fixed order of the instance's own",
                "n_fields": self.n_fields,
                "n_outcomes": self.n_codes,
                "query": "code (row of `codebook`, nearest centre) of receptive field target[1] "
                         "after saccade id target[0]",
            }
        return {
            "world": self.name,
            "motor_names": ["x", "y"],
            "motor_low": [0, 0],
            "motor_high": [self.scene_size - self.camera] * 2,
            "sensor_names": [f"p{r}_{c}" for r in range(self.camera) for c in range(self.camera)],
            "sensor_dtype": "uint8",
            "commands": self.commands.tolist(),
            "command_names": list(SACCADE_NAMES),
            "fields": self.field_pixels().tolist(),
            "pixel_order": ("unknown: each field's pixels in a fixed order of its own"
                            if self.permute_fields else "row-major within each field"),
            "n_outcomes": self.n_codes,
            "query": "code (row of `codebook`, nearest centre, pixels in the camera's row-major "
                     "order) of field target[1] after saccade target[0]",
        }

    @property
    def n_contingencies(self) -> int:
        return self.n_fields

    # -- evaluation ----------------------------------------------------------------------------
    @property
    def map_shape(self) -> tuple[int, int] | None:
        """The visual-field map's shape, asked where the description lists the fields."""
        return None if self.body_hidden else (len(self.commands), self.n_fields)

    @property
    def pixel_map_shape(self) -> tuple[int, int] | None:
        """The pixel map's shape, asked where the body is hidden."""
        return (len(self.commands), self.n_pixels) if self.body_hidden else None

    def scored_steps(self, test_truth: Mapping[str, np.ndarray]) -> ScoredSteps:
        """No per-step truth: the contingencies are the saccades' shifts, scored as the map."""
        return ScoredSteps(None, None, 0)

    def evaluator_view(self, train, test, setup_truth: Mapping[str, np.ndarray]):
        """Each field's pixels in the camera's own order.

        The prediction outcomes are codes of the fields' contents; an agent that reads its
        pixels in a hidden order (``permute_fields``, a hidden body) is scored on the same
        outcomes, so the implied predictor and the leftover predictability read the camera's
        order (from the hidden permutation).  With a hidden body the view's description also
        carries ``pixel_source`` (evaluator only), which puts a method's pixel map in camera
        order.  The method itself only ever sees its own order.
        """
        if self.body_hidden:
            src = np.asarray(setup_truth["pixel_source"], np.int64)
            return tuple(type(o)(o.t, o.episode, o.motor, o.command, self.to_camera(o.sensor, src),
                                 dict(o.description, pixel_source=src)) for o in (train, test))
        if not self.permute_fields:
            return train, test
        perm = setup_truth["field_permutation"]
        return tuple(type(o)(o.t, o.episode, o.motor, o.command, self.unpermute(o.sensor, perm),
                             o.description) for o in (train, test))

    def saccade_index(self, command: np.ndarray) -> np.ndarray:
        """Index of each command in the saccade set (a hidden body's command is the index)."""
        if self.body_hidden:
            return np.asarray(command)[:, 0].astype(np.int64)
        match = np.all(command[:, None, :] == self.commands[None, :, :], axis=2)
        return match.argmax(axis=1).astype(np.int64)

    def field_codes(self, codebook: np.ndarray, sensor: np.ndarray) -> np.ndarray:
        """(n_steps, n_fields) code of every field of every image (camera order)."""
        pix = self.field_pixels()
        return self.encode(codebook, sensor[:, pix].reshape(len(sensor), len(pix), -1))

    def camera_pixel_map(self, view, outputs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The method's pixel map in camera order (evaluator view ``view``): its ``pixel_map``
        re-indexed, the reference rows' ``pixel_map_camera`` as is, or (body in the description)
        its visual-field map expanded to pixels; all -1 if it gives none of them."""
        if outputs.get("pixel_map_camera") is not None:
            return np.asarray(outputs["pixel_map_camera"], np.int64)
        if outputs.get("pixel_map") is not None:
            src = view.description.get("pixel_source")
            m = np.asarray(outputs["pixel_map"], np.int64)
            return m if src is None else self.map_to_camera(m, np.asarray(src))
        out = np.full((len(self.commands), self.n_pixels), -1, np.int64)
        vf = outputs.get("visual_field_map")
        if vf is not None and not self.body_hidden:
            out = metrics.expand_field_map(np.asarray(vf), self.field_pixels(), self.n_pixels)
        return out

    def masked_codes(self, codebook: np.ndarray, sensor: np.ndarray, source: np.ndarray
                     ) -> np.ndarray:
        """Nearest code of the pixels a field will show, from the image before the saccade.

        ``source`` (n, field**2): per sample, the camera pixel before the saccade of each pixel
        of the target field after it (-1: none); the distance to each code counts only the
        pixels with a source.  ``n_codes`` where no pixel has one.
        """
        known = source >= 0
        x = np.where(known, sensor[np.arange(len(sensor))[:, None], np.maximum(source, 0)], 0)
        x, m = x.astype(np.float64), known.astype(np.float64)
        d = (x * x).sum(1)[:, None] - 2 * x @ codebook.T + m @ (codebook ** 2).T
        return np.where(known.any(axis=1), d.argmin(axis=1), len(codebook)).astype(np.int64)

    def implied_log_proba(self, train, test, outputs: Mapping[str, np.ndarray], queries,
                          answers: np.ndarray, alpha: float | str,
                          info: dict | None = None) -> np.ndarray:
        """"After saccade q, what code will field b hold?" from its source's code.

        With the fields in the description, ``map[q, b] = a``: the code of field b after saccade
        q is predicted from the code of field a before it, with statistics
        P(code_b' | q, code_a) counted on train transitions.  With a hidden body, from the
        nearest code of the pixels the method's pixel map names as sources of field b's pixels
        (:meth:`masked_codes`).  Where the map names no source (or no map is given), from
        P(code_b' | q) alone.
        """
        if self.body_hidden:
            return self.pixel_log_proba(train, test, self.camera_pixel_map(train, outputs),
                                        queries, answers, alpha, info)
        vf_map = outputs.get("visual_field_map")
        vf_map = np.full(self.map_shape, -1) if vf_map is None else np.asarray(vf_map)
        codebook = queries.alphabet["codebook"]
        k, n_f = self.n_codes, self.n_fields
        c_train, c_test = self.field_codes(codebook, train.sensor), self.field_codes(codebook, test.sensor)
        i, j = train.transitions()
        sacc = self.saccade_index(train.command[j])
        q_sacc = queries.target[:, 0].astype(np.int64)
        q_field = queries.target[:, 1].astype(np.int64)
        src = vf_map[q_sacc, q_field]
        q_src_code = np.where(src >= 0, c_test[queries.step, np.maximum(src, 0)], k)  # k: no source
        # train samples: for every transition and every field b, the source code per the map;
        # transition-major, so contiguous held-out folds hold whole stretches of scenes
        b = np.tile(np.arange(n_f), len(i))
        s = np.repeat(sacc, n_f)
        a = vf_map[s, b]
        t_src_code = np.where(a >= 0, c_train[np.repeat(i, n_f), np.maximum(a, 0)], k)
        t_out = c_train[np.repeat(j, n_f), b]
        return implied_log_proba(s * n_f + b, t_src_code, t_out, q_sacc * n_f + q_field,
                                 q_src_code, answers, k, alpha, info)

    def pixel_log_proba(self, train, test, camera_map: np.ndarray, queries, answers: np.ndarray,
                        alpha: float | str, info: dict | None = None) -> np.ndarray:
        """The implied predictor of a pixel map in camera order (see :meth:`implied_log_proba`)."""
        codebook = queries.alphabet["codebook"]
        k, n_f, pix = self.n_codes, self.n_fields, self.field_pixels()
        sources = camera_map[:, pix]                                  # (Q, F, field**2)
        i, j = train.transitions()
        sacc = self.saccade_index(train.command[j])
        b = np.tile(np.arange(n_f), len(i))
        s = np.repeat(sacc, n_f)
        t_src_code = self.masked_codes(codebook, train.sensor[np.repeat(i, n_f)], sources[s, b])
        t_out = self.field_codes(codebook, train.sensor)[np.repeat(j, n_f), b]
        q_sacc = queries.target[:, 0].astype(np.int64)
        q_field = queries.target[:, 1].astype(np.int64)
        q_src_code = self.masked_codes(codebook, test.sensor[queries.step], sources[q_sacc, q_field])
        return implied_log_proba(s * n_f + b, t_src_code, t_out, q_sacc * n_f + q_field,
                                 q_src_code, answers, k, alpha, info)

    def structure_free_outputs(self, n_train: int, n_test: int) -> dict[str, np.ndarray]:
        out = super().structure_free_outputs(n_train, n_test)
        if self.body_hidden:
            out["pixel_map"] = np.full(self.pixel_map_shape, -1, np.int64)
        return out

    def chance_outputs(self, rng: np.random.Generator, n_train: int,
                       n_test: int) -> dict[str, np.ndarray]:
        out = super().chance_outputs(rng, n_train, n_test)
        if self.body_hidden:
            out["pixel_map"] = rng.integers(-1, self.n_pixels, self.pixel_map_shape)
        return out

    def truth_outputs(self, train_truth: Mapping[str, np.ndarray],
                      test_truth: Mapping[str, np.ndarray], n_train: int,
                      n_test: int) -> dict[str, np.ndarray]:
        """The true map: the visual-field map, or (hidden body) the pixel map in camera order
        (``pixel_map_camera``, a reference row's own output: the agent's order is hidden)."""
        out = self.structure_free_outputs(n_train, n_test)
        if self.body_hidden:
            return dict(out, pixel_map_camera=self.pixel_map())
        return dict(out, visual_field_map=self.visual_field_map())

    def state_majority_outputs(self, train, test, train_truth: Mapping[str, np.ndarray],
                               seed: int) -> dict[str, np.ndarray]:
        """The analytic map: no discretisation to choose a partition of."""
        return self.truth_outputs(train_truth, {}, len(train), len(test))

    def extra_metrics(self, train, test, queries, outputs: Mapping[str, np.ndarray]
                      ) -> dict[str, Any]:
        """The graded pixel-map score, the visual-field map's accuracy (where the fields are in
        the description), and the environment-induced predictability the map leaves."""
        pmap = self.camera_pixel_map(train, outputs)
        vf = outputs.get("visual_field_map")
        true_map = self.visual_field_map()
        if self.body_hidden:
            linked = self.linked_fields(pmap)
        else:
            linked = self.linked_fields_of(true_map if vf is None else np.asarray(vf))
        return {"pixel_map_score": metrics.pixel_map_score(pmap, self.pixel_map()),
                "visual_field_accuracy": None if vf is None or self.body_hidden
                else metrics.map_accuracy(vf, true_map),
                "env_predictability_bits": self.environment_predictability(
                    test, queries.alphabet["codebook"], linked)}

    def linked_fields_of(self, vf_map: np.ndarray) -> np.ndarray:
        """(Q, B, A) bool: field b after saccade q is linked to field a before it by the map."""
        return vf_map[:, :, None] == np.arange(self.n_fields)[None, None, :]

    def linked_fields(self, camera_map: np.ndarray) -> np.ndarray:
        """(Q, B, A) bool: some pixel of field b after saccade q has its source in field a."""
        pix = self.field_pixels()
        field_of = np.empty(self.n_pixels, np.int64)
        field_of[pix] = np.arange(self.n_fields)[:, None]
        src = camera_map[:, pix]                                          # (Q, B, field**2)
        hit = (src[..., None] >= 0) & (field_of[np.maximum(src, 0)][..., None]
                                      == np.arange(self.n_fields))
        return hit.any(axis=2)

    def environment_predictability(self, obs, codebook: np.ndarray, linked: np.ndarray) -> float:
        """Mean bias-corrected MI (bits) of field pairs (a before, b after) not linked by the
        map (``linked``: (Q, B, A) bool); it must vanish on white noise."""
        codes = self.field_codes(codebook, obs.sensor)
        i, j = obs.transitions()
        sacc = self.saccade_index(obs.command[j])
        k = len(codebook)
        values = []
        for q in range(len(self.commands)):       # 8 x 16 pairs: a small fixed loop
            sel = sacc == q
            for a in range(self.n_fields):
                for b in range(self.n_fields):
                    if linked[q, b, a]:
                        continue
                    values.append(metrics.mutual_information_bits(codes[i[sel], a],
                                                                  codes[j[sel], b], k))
        return float(np.mean(values)) if values else 0.0
