"""World 3, "discovering the visual field": a 10x10 camera of 4 receptive fields that saccades.

Scenes are white squares on black (or white noise, the paper's control).  The camera is split
into four 5x5 receptive fields (numbered row-major: 0 top-left, 1 top-right, 2 bottom-left,
3 bottom-right) and moves by one of 8 saccades of 5 pixels.  After a saccade some fields see
what another field saw before: that analytic *visual-field map* is the structure to discover.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar, Mapping

import numpy as np

from .. import metrics
from ..predictor import implied_log_proba
from .base import QuerySet, Rollout, ScoredSteps, World
from .policies import Saccades

#: The 8 saccade directions (dx, dy), image coordinates (y grows downwards): N, NE, E, SE, S, SW, W, NW.
DIRECTIONS = np.array([(0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1)])
SACCADE_NAMES = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
#: the probability mass the noiseless simulator leaves to all outcomes together (never log 0)
SIMULATOR_FLOOR = 1e-9


@dataclass(frozen=True)
class Retina(World):
    """Parameters of the retina world."""

    name: ClassVar[str] = "retina"
    truth_label: ClassVar[str] = ""
    headline: ClassVar[str] = "visual_field_accuracy"
    headline_range: ClassVar[tuple[float, float]] = (0.0, 1.0)
    headline_title: ClassVar[str] = "VF accuracy"
    table_metrics: ClassVar[tuple[tuple[str, str], ...]] = (
        ("leftover predictability (bits)", "env_predictability_bits"),)
    required_metrics: ClassVar[tuple[str, ...]] = ("visual_field_accuracy",
                                                   "env_predictability_bits", "nll_nats",
                                                   "bits_gained")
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

    def static_truth(self) -> dict[str, np.ndarray]:
        return {"visual_field_map": self.visual_field_map()}

    def setup_truth(self, setup: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The naive agent's pixel order: ``field_permutation[b, j]`` is the pixel of field b (row-major
        within the field) that its sensor j reads."""
        return {"field_permutation": np.asarray(setup["field_permutation"])} if self.permute_fields else {}

    # -- the naive agent's pixel order ---------------------------------------------------------
    def setup(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """With ``permute_fields``, one fixed random order of the pixels per receptive field."""
        if not self.permute_fields:
            return {}
        return {"field_permutation": np.stack([rng.permutation(self.field ** 2)
                                               for _ in range(self.n_fields)]).astype(np.int64)}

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
        command = np.where(cmd.reshape(-1, 1) >= 0, self.commands[np.maximum(cmd.reshape(-1), 0)], 0)
        obs = {
            "t": np.tile(np.arange(n, dtype=np.int64), n_scenes),
            "episode": episode,
            "motor": xy.astype(np.float64),
            "command": command.astype(np.float64),
            "sensor": self.view(images, episode, xy),
        }
        if self.permute_fields:
            obs["sensor"] = self.permute(obs["sensor"], setup["field_permutation"])
        truth = {"scene": episode.copy(), "saccade": cmd.reshape(-1).astype(np.int64)}
        episode_truth = {"kind": np.full(n_scenes, 0 if self.kind == "squares" else 1, np.int64),
                         "image": images.reshape(n_scenes, -1)}
        return Rollout(obs=obs, truth=truth, episode_truth=episode_truth)

    def codebook(self, train: Rollout, rng: np.random.Generator,
                 setup: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """The dataset's fixed K-means codebook of field contents, shared by all fields.

        Fitted on the train split's observations only (every field of every step), in the
        camera's own pixel order (with ``permute_fields``, the readings are put back in order:
        the outcomes are the world's, whatever order the agent reads its pixels in).
        """
        from sklearn.cluster import KMeans
        from threadpoolctl import threadpool_limits

        sensor = train.obs["sensor"]
        if self.permute_fields:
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
        """"After saccade q, what code will field b hold?", asked on probe scenes seen once.

        A probe is a fresh scene (no other episode shows it) observed for a single step: one
        image.  Its queries are every saccade that keeps the camera inside, for every field.
        The camera never stands at a query's destination, so only what the visual-field map
        carries over from the one image can be known of the answer.
        """
        code_rng, probe_rng = rng.spawn(2)
        codebook = self.codebook(train, code_rng, setup)
        n_sacc, n_f = len(self.commands), self.n_fields
        # on average ~27 of the 32 (saccade, field) pairs keep the camera inside: ample probes
        n_probe = -(-self.n_queries // (n_sacc * n_f // 2))
        probe = self.probe_scenes(setup, int(test.obs["episode"].max()) + 1, n_probe, probe_rng)
        high = self.scene_size - self.camera
        xy = probe.obs["motor"].astype(np.int64)
        dest = xy[:, None, :] + self.commands[None, :, :]                      # (P, Q, 2)
        valid = np.all((dest >= 0) & (dest <= high), axis=2)
        p_idx, sacc = np.nonzero(valid)                                        # probe-major
        p_idx, sacc = np.repeat(p_idx, n_f), np.repeat(sacc, n_f)
        target_field = np.tile(np.arange(n_f), len(p_idx) // n_f)
        p_idx, sacc, target_field = (a[: self.n_queries] for a in (p_idx, sacc, target_field))
        images = probe.episode_truth["image"].reshape(-1, self.scene_size, self.scene_size)
        after = self.view(images, p_idx, xy[p_idx] + self.commands[sacc])
        content = after[np.arange(len(p_idx))[:, None], self.field_pixels()[target_field]]
        inputs = {"step": (test.n_steps + p_idx).astype(np.int64),
                  "target": np.column_stack([sacc, target_field]).astype(np.float64),
                  "codebook": codebook}
        return QuerySet(inputs=inputs, answers={"outcome": self.encode(codebook, content)},
                        probe=probe)

    def probe_scenes(self, setup: Mapping[str, np.ndarray], first: int, n_probe: int,
                     rng: np.random.Generator) -> Rollout:
        """``n_probe`` fresh scenes of one step each (episode and scene ids from ``first``)."""
        roll = replace(self, saccades_per_scene=0, test_scenes=n_probe).rollout(setup, "test", rng)
        roll.obs["episode"] += first
        roll.truth["scene"] += first
        return roll

    def simulator_log_proba(self, setup_truth: Mapping[str, np.ndarray], queries, test,
                            test_truth) -> np.ndarray:
        """The code of each queried field's true content after the saccade (scenes are
        noiseless images: a point mass, floored at :data:`SIMULATOR_FLOOR`)."""
        images = np.asarray(test_truth.episodes["image"]).reshape(-1, self.scene_size,
                                                                   self.scene_size)
        sacc = queries.target[:, 0].astype(np.int64)
        field = queries.target[:, 1].astype(np.int64)
        ep = np.asarray(test.episode)[queries.step] - int(np.asarray(test.episode).min())
        after = self.view(images, ep, test.motor[queries.step].astype(np.int64) + self.commands[sacc])
        code = self.encode(queries.alphabet["codebook"],
                           after[np.arange(len(sacc))[:, None], self.field_pixels()[field]])
        k = self.n_codes
        lp = np.full((len(code), k), np.log(SIMULATOR_FLOOR / k))
        lp[np.arange(len(code)), code] = np.log(1.0 - SIMULATOR_FLOOR + SIMULATOR_FLOOR / k)
        return lp

    def description(self) -> dict[str, Any]:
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
    def map_shape(self) -> tuple[int, int]:
        return (len(self.commands), self.n_fields)

    def scored_steps(self, test_truth: Mapping[str, np.ndarray]) -> ScoredSteps:
        """No per-step truth: the contingencies are the saccades' shifts, scored as the map."""
        return ScoredSteps(None, None, 0)

    def evaluator_view(self, train, test, setup_truth: Mapping[str, np.ndarray]):
        """Each field's pixels in the camera's own order.

        The prediction outcomes are codes of the fields' contents; a naive agent that reads its
        pixels permuted (``permute_fields``) is scored on the same outcomes, so the implied
        predictor and the leftover predictability read the fields in camera order (from the
        hidden permutation).  The method itself only ever sees its own order.
        """
        if not self.permute_fields:
            return train, test
        perm = setup_truth["field_permutation"]
        return tuple(type(o)(o.t, o.episode, o.motor, o.command, self.unpermute(o.sensor, perm),
                             o.description) for o in (train, test))

    def saccade_index(self, command: np.ndarray) -> np.ndarray:
        """Index of each command in the saccade set."""
        match = np.all(command[:, None, :] == self.commands[None, :, :], axis=2)
        return match.argmax(axis=1).astype(np.int64)

    def field_codes(self, codebook: np.ndarray, sensor: np.ndarray) -> np.ndarray:
        """(n_steps, n_fields) code of every field of every image (camera order)."""
        pix = self.field_pixels()
        return self.encode(codebook, sensor[:, pix].reshape(len(sensor), len(pix), -1))

    def implied_log_proba(self, train, test, outputs: Mapping[str, np.ndarray], queries,
                          answers: np.ndarray, alpha: float | str,
                          info: dict | None = None) -> np.ndarray:
        """"After saccade q, what code will field b hold?" from its source field's code.

        With ``map[q, b] = a``, the code of field b after saccade q is predicted from the code of
        field a before it, with statistics P(code_b' | q, code_a) counted on train transitions;
        where the map says -1 (or no map is given), from P(code_b' | q) alone.
        """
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

    def truth_outputs(self, train_truth: Mapping[str, np.ndarray],
                      test_truth: Mapping[str, np.ndarray], n_train: int,
                      n_test: int) -> dict[str, np.ndarray]:
        return dict(self.structure_free_outputs(n_train, n_test),
                    visual_field_map=self.visual_field_map())

    def oracle_outputs(self, train, test, train_truth: Mapping[str, np.ndarray],
                       seed: int) -> dict[str, np.ndarray]:
        """The analytic map: no discretisation to choose a partition of."""
        return self.truth_outputs(train_truth, {}, len(train), len(test))

    def extra_metrics(self, train, test, queries, outputs: Mapping[str, np.ndarray]
                      ) -> dict[str, Any]:
        """Visual-field map accuracy, and the environment-induced predictability it leaves."""
        vf = outputs.get("visual_field_map")
        true_map = self.visual_field_map()
        return {"visual_field_accuracy": None if vf is None else metrics.map_accuracy(vf, true_map),
                "env_predictability_bits": self.environment_predictability(
                    test, queries.alphabet["codebook"], true_map if vf is None else vf)}

    def environment_predictability(self, obs, codebook: np.ndarray, vf_map: np.ndarray) -> float:
        """Mean bias-corrected MI (bits) of field pairs (a before, b after) not linked by the
        map; it must vanish on white noise."""
        codes = self.field_codes(codebook, obs.sensor)
        i, j = obs.transitions()
        sacc = self.saccade_index(obs.command[j])
        k = len(codebook)
        values = []
        for q in range(len(self.commands)):       # 8 x 16 pairs: a small fixed loop
            sel = sacc == q
            for a in range(self.n_fields):
                for b in range(self.n_fields):
                    if vf_map[q, b] == a:
                        continue
                    values.append(metrics.mutual_information_bits(codes[i[sel], a],
                                                                  codes[j[sel], b], k))
        return float(np.mean(values)) if values else 0.0
