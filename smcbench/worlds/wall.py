"""World 1, "discovering the environment": a rotating distance sensor in front of a moving wall.

One motor sets the sensor's angle theta in [-theta_max, theta_max]; the sensor reads the distance
to the wall along its ray.  The wall stands at one of ``n_walls`` base distances ``d_w`` and
jumps, rarely, to another.  Each wall position is an environmental state, and so a contingency:
a one-dimensional manifold in the (sensor, motor) space.

With ``relief_sd = 0`` (the paper's setting) the wall is flat and the reading is
``min(d_w / cos(theta), s_max)``: every wall's curve is one scaled copy of the others, so a
single reading already tells the wall (``s cos(theta) = d_w``).  With ``relief_sd > 0`` each wall
position carries its own random smooth relief ``h_w`` (a Gaussian-process draw, random Fourier
features of length scale ``relief_scale``), the reading is
``clip((d_w + relief_sd h_w(theta)) / cos(theta) + noise, s_lo, s_max)`` and the walls' curves
cross and interleave: only following the readings along the motor tells them apart.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Iterator, Mapping

import numpy as np
from scipy.special import log_ndtr

from ..predictor import implied_log_proba
from .base import QuerySet, Rollout, World, majority_outputs
from .policies import Babbling

if TYPE_CHECKING:
    from ..observations import Observations

#: names of the relief's random Fourier features in the setup (and in ``/truth/setup``)
RELIEF_KEYS = ("relief_freq", "relief_phase", "relief_weight")


@dataclass(frozen=True)
class Wall(World):
    """Parameters of the wall world (defaults reproduce the paper's flat wall exactly)."""

    name: ClassVar[str] = "wall"
    truth_label: ClassVar[str] = "wall"
    query_needs: ClassVar[dict[str, tuple[str, ...]] | None] = {"test": ("truth.wall",)}
    size_unit: ClassVar[str] = "steps"
    quick_overrides: ClassVar[dict[str, Any]] = {
        "train_steps": 24000, "test_steps": 8000, "episode_steps": 4000, "n_queries": 2000,
        "n_walls": 5, "p_env": 0.002}
    transition_label: ClassVar[str] = r"$P(X_q \mid X_p)$, transition probability (log scale)"
    #: motor-angle bins of the implied predictor's context
    context_bins: ClassVar[int] = 20
    #: discrete states of the ``@state-majority`` row (the paper's K)
    oracle_states: ClassVar[int] = 430

    theta_max: float = float(np.pi / 4)
    s_max: float = 3.8
    n_walls: int = 15
    d_min: float = 1.0
    d_max: float = 3.0
    p_motor: float = 0.5
    step_sd: float = 0.2
    p_env: float = 1e-3
    train_steps: int = 200_000
    test_steps: int = 100_000
    episode_steps: int = 20_000
    n_queries: int = 20_000
    n_outcome_bins: int = 20
    #: standard deviation of each wall's relief (0: the paper's flat wall)
    relief_sd: float = 0.0
    #: length scale of the relief along the motor angle (rad)
    relief_scale: float = 0.15
    #: random Fourier features per wall's relief
    relief_features: int = 64
    #: standard deviation of the sensor's Gaussian noise
    noise_sd: float = 0.0
    #: lowest reading (the sensor's near limit)
    s_lo: float = 0.05

    def validate(self) -> None:
        checks = [
            ("theta_max", 0 < self.theta_max < np.pi / 2),
            ("s_max", self.s_max > 0),
            ("n_walls", self.n_walls >= 2),
            ("d_max", self.d_max > self.d_min > 0),
            ("p_motor", 0 <= self.p_motor <= 1),
            ("step_sd", self.step_sd >= 0),
            ("p_env", 0 <= self.p_env <= 1),
            ("episode_steps", self.episode_steps >= 2),
            ("train_steps", self.train_steps >= self.episode_steps
             and self.train_steps % self.episode_steps == 0),
            ("test_steps", self.test_steps >= self.episode_steps
             and self.test_steps % self.episode_steps == 0),
            ("n_queries", self.n_queries >= 1),
            ("n_outcome_bins", self.n_outcome_bins >= 2),
            ("relief_sd", self.relief_sd >= 0),
            ("relief_scale", self.relief_scale > 0),
            ("relief_features", self.relief_features >= 1),
            ("noise_sd", self.noise_sd >= 0),
            ("s_lo", 0 < self.s_lo < self.s_max),
        ]
        for key, ok in checks:
            if not ok:
                raise ValueError(f"parameter {key!r} of world 'wall' is out of range "
                                 f"({key}={getattr(self, key)!r}; steps must be whole episodes)")

    # -- setup: the reliefs ------------------------------------------------------------------
    def setup(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Each wall's relief as random Fourier features (frequency, phase, weight), each
        ``(n_walls, relief_features)``; nothing for a flat wall (``relief_sd = 0``).

        ``h_w(theta) = sum_j weight_wj cos(freq_wj theta + phase_wj)`` approximates a draw of a
        unit-variance Gaussian process with squared-exponential kernel of length scale
        ``relief_scale`` (frequencies ``N(0, 1 / relief_scale^2)``, weights ``N(0, 2 / J)``).
        """
        if self.relief_sd <= 0:
            return {}
        shape = (self.n_walls, self.relief_features)
        return {"relief_freq": rng.normal(0.0, 1.0 / self.relief_scale, shape),
                "relief_phase": rng.uniform(0.0, 2 * np.pi, shape),
                "relief_weight": rng.normal(0.0, 1.0, shape) * np.sqrt(2.0 / self.relief_features)}

    def setup_truth(self, setup: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The reliefs, logged as ``/truth/setup`` (one row per wall position)."""
        return {k: np.asarray(setup[k], np.float64) for k in RELIEF_KEYS if k in setup}

    # -- physics -----------------------------------------------------------------------------
    @property
    def distances(self) -> np.ndarray:
        """The walls' base distances ``d_w``, nearest first."""
        return np.linspace(self.d_min, self.d_max, self.n_walls)

    def profile(self, setup: Mapping[str, np.ndarray], theta: np.ndarray,
                wall: np.ndarray) -> np.ndarray:
        """Noise-free, unclipped distance along the ray: ``(d_w + relief_sd h_w(theta)) / cos``.

        Vectorised per wall position (one pass over the steps of each wall, never per step).
        """
        theta = np.asarray(theta, np.float64)
        wall = np.asarray(wall, np.int64)
        base = self.distances[wall]
        if self.relief_sd > 0:
            missing = [k for k in RELIEF_KEYS if k not in setup]
            if missing:
                raise ValueError(f"the setup of a relief wall lacks {', '.join(missing)}")
            freq, phase, weight = (np.asarray(setup[k], np.float64) for k in RELIEF_KEYS)
            base = base.copy()
            for w in np.unique(wall):
                sel = wall == w
                arg = theta[sel, None] * freq[w] + phase[w]
                base[sel] += self.relief_sd * (np.cos(arg) * weight[w]).sum(axis=1)
        return base / np.cos(theta)

    def sense(self, setup: Mapping[str, np.ndarray], theta: np.ndarray, wall: np.ndarray,
              rng: np.random.Generator | None = None) -> np.ndarray:
        """The reading: the profile, plus ``N(0, noise_sd^2)`` drawn from ``rng`` when
        ``noise_sd > 0`` (none without ``rng``), clipped to ``[s_lo, s_max]``."""
        reading = self.profile(setup, theta, wall)
        if self.noise_sd > 0 and rng is not None:
            reading = reading + rng.normal(0.0, self.noise_sd, reading.shape)
        return np.clip(reading, self.s_lo, self.s_max)

    def outcome_edges(self) -> np.ndarray:
        """Edges of the fixed sensor bins of the prediction task.

        Flat wall: from the nearest wall to ``s_max``, the last bin is saturation.  Relief:
        from three relief standard deviations in front of the nearest wall (at least ``s_lo``)
        to ``s_max``; readings outside are clipped into the end bins.
        """
        if self.relief_sd <= 0:
            return np.linspace(self.d_min, self.s_max, self.n_outcome_bins)
        return np.linspace(max(self.s_lo, self.d_min - 3 * self.relief_sd), self.s_max,
                           self.n_outcome_bins)

    def outcome_bin(self, reading: np.ndarray) -> np.ndarray:
        """Outcome index of each reading among :meth:`outcome_edges`."""
        edges = self.outcome_edges()
        index = np.searchsorted(edges, reading, side="right") - 1
        if self.relief_sd > 0:
            return np.clip(index, 0, self.n_outcome_bins - 1).astype(np.int64)
        inner = np.clip(index, 0, len(edges) - 2)
        return np.where(reading >= self.s_max, self.n_outcome_bins - 1, inner).astype(np.int64)

    # -- generation ----------------------------------------------------------------------------
    def split_size(self, split: str) -> int:
        return self.train_steps if split == "train" else self.test_steps

    #: steps simulated at once when a split streams to disk (rounded down to whole episodes)
    BLOCK_STEPS: ClassVar[int] = 1 << 20

    def rollout_batches(self, setup: Mapping[str, np.ndarray], split: str,
                        rng: np.random.Generator) -> Iterator[Rollout]:
        """Blocks of whole episodes: the first from ``rng``, block b > 0 from ``rng.spawn``'s b-th child.

        A split of at most ``BLOCK_STEPS`` steps (every standard dataset) is one block drawn
        from the split's own generator; a longer one never holds more than a block in memory.
        """
        n_ep, n = self.split_size(split) // self.episode_steps, self.episode_steps
        per = max(1, self.BLOCK_STEPS // n)
        starts = list(range(0, n_ep, per))
        streams = [rng] + rng.spawn(len(starts) - 1)
        for first, block_rng in zip(starts, streams):
            yield self._episodes(setup, first, min(per, n_ep - first), block_rng)

    def _episodes(self, setup: Mapping[str, np.ndarray], first: int, n_ep: int,
                  rng: np.random.Generator) -> Rollout:
        """Episodes ``first .. first + n_ep - 1``, vectorised over episodes and steps (the
        sensor noise is drawn last, so a noise-free wall draws exactly the same numbers)."""
        n = self.episode_steps
        policy = Babbling(p_move=self.p_motor, step_sd=self.step_sd)
        theta = policy.trajectory(n_ep, n, -self.theta_max, self.theta_max, rng)
        command = np.diff(theta, axis=1, prepend=theta[:, :1])
        # the wall: a jump process to a uniformly drawn *other* position
        jumps = rng.random((n_ep, n)) < self.p_env
        jumps[:, 0] = False
        offsets = rng.integers(1, self.n_walls, (n_ep, n)) * jumps
        del jumps
        start = rng.integers(0, self.n_walls, n_ep)
        wall = (start[:, None] + np.cumsum(offsets, axis=1)) % self.n_walls
        del offsets
        theta, command, wall = theta.ravel(), command.ravel(), wall.ravel()
        obs = {
            "t": np.tile(np.arange(n, dtype=np.int64), n_ep),
            "episode": np.repeat(np.arange(first, first + n_ep, dtype=np.int64), n),
            "motor": theta[:, None],
            "command": command[:, None],
            "sensor": self.sense(setup, theta, wall, rng)[:, None],
        }
        return Rollout(obs=obs, truth={"wall": wall.astype(np.int64)})

    def queries(self, setup: Mapping[str, np.ndarray], train: Rollout, test: Rollout,
                rng: np.random.Generator) -> QuerySet:
        """"What will I sense if I turn to theta*?", from random test steps, theta* uniform
        (the answer is the simulator's reading there, noise included)."""
        walls = test.truth["wall"]
        step = np.sort(rng.integers(0, len(walls), self.n_queries))
        target = rng.uniform(-self.theta_max, self.theta_max, self.n_queries)
        reading = self.sense(setup, target, walls[step], rng)
        inputs = {"step": step.astype(np.int64), "target": target[:, None],
                  "outcome_edges": self.outcome_edges()}
        return QuerySet(inputs=inputs, answers={"outcome": self.outcome_bin(reading)})

    # -- description ---------------------------------------------------------------------------
    def description(self) -> dict[str, Any]:
        return {
            "world": self.name,
            "motor_names": ["theta"],
            "motor_low": [-self.theta_max], "motor_high": [self.theta_max],
            "sensor_names": ["distance"],
            "sensor_dtype": "float64",
            "commands": None,  # continuous
            "n_outcomes": self.n_outcome_bins,
            "query": "outcome bin of the distance read after turning to motor angle `target`",
        }

    @property
    def n_contingencies(self) -> int:
        return self.n_walls

    # -- evaluation ----------------------------------------------------------------------------
    def motor_context(self, motor: np.ndarray) -> np.ndarray:
        """The implied predictor's context of a motor angle: its bin among ``context_bins``."""
        edges = np.linspace(-self.theta_max, self.theta_max, self.context_bins + 1)[1:-1]
        return np.searchsorted(edges, np.asarray(motor).reshape(-1)).astype(np.int64)

    def implied_log_proba(self, train, test, outputs: Mapping[str, np.ndarray], queries,
                          answers: np.ndarray, alpha: float | str,
                          info: dict | None = None) -> np.ndarray:
        """"What will I read at theta*?" from the readings seen near theta* in the contingency
        of the query's step (train samples: every train step)."""
        return implied_log_proba(
            np.asarray(outputs["labels_train"]), self.motor_context(train.motor),
            self.outcome_bin(train.sensor.reshape(-1)),
            np.asarray(outputs["labels_test"])[queries.step], self.motor_context(queries.target),
            answers, queries.n_outcomes, alpha, info)

    #: steps whose likelihoods under every wall are computed at once
    BOUND_CHUNK: ClassVar[int] = 1 << 15

    def single_reading_bound(self, setup_truth: Mapping[str, np.ndarray], obs: "Observations",
                             truth: Mapping[str, np.ndarray]) -> np.ndarray:
        """The Bayes-optimal wall of each step of one split from its own (sensor, motor) reading.

        The posterior of wall w is its prior times the reading's likelihood under the
        simulator's law: Gaussian around the wall's noise-free profile with ``noise_sd`` (a
        clipped reading: the mass beyond the clip).  A noise-free wall uses a standard
        deviation of float rounding, so the nearest curve wins and exact ties (curves
        crossing, saturation) go to the more frequent wall.  The prior is each wall's share of
        the split's own steps in ``truth`` (not the law's uniform prior): no label from one reading
        does better on this split in expectation, so it bounds the single-reading methods (the
        ``@bound-single-reading`` reference row).  On a short split that visits few walls this
        prior alone says much; on the standard wall it adds about 0.01 ARI to the uniform one.
        """
        theta = np.asarray(obs.motor, np.float64).reshape(len(obs), -1)[:, 0]
        reading = np.asarray(obs.sensor, np.float64).reshape(len(obs), -1)[:, 0]
        labels = np.asarray(truth[self.truth_label], np.int64).reshape(-1)
        if len(labels) != len(theta):
            raise ValueError(f"truth has {len(labels)} steps, the observations {len(theta)}")
        with np.errstate(divide="ignore"):
            log_prior = np.log(np.bincount(labels, minlength=self.n_walls) / max(len(labels), 1))
        sd = self.noise_sd if self.noise_sd > 0 else 64 * np.finfo(np.float64).eps * self.s_max
        grid, table = self.relief_table(setup_truth)
        out = np.empty(len(theta), np.int64)
        for a in range(0, len(theta), self.BOUND_CHUNK):
            th, x = theta[a:a + self.BOUND_CHUNK], reading[a:a + self.BOUND_CHUNK, None]
            mean = np.stack([np.interp(th, grid, row) for row in table], axis=1) / np.cos(th)[:, None]
            ll = np.where(x >= self.s_max, log_ndtr((mean - self.s_max) / sd),
                          np.where(x <= self.s_lo, log_ndtr((self.s_lo - mean) / sd),
                                   -0.5 * ((x - mean) / sd) ** 2))
            out[a:a + len(th)] = (ll + log_prior).argmax(axis=1)
        return out

    #: points of the tabulated relief (see :meth:`relief_table`)
    RELIEF_GRID: ClassVar[int] = 1 << 14

    def relief_table(self, setup: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Each wall's distance along the wall's normal, ``d_w + relief_sd h_w(theta)``, on
        :data:`RELIEF_GRID` angles over the motor range: ``(grid, (n_walls, len(grid)))``.

        Linear interpolation of this table is within ``Δ² max|h''| relief_sd / 8`` of the law
        (about 1e-7 at the standard relief's 0.15 rad scale, far below any sensor noise), and
        costs one interpolation per wall instead of the relief's 64 cosines per step.
        """
        grid = np.linspace(-self.theta_max, self.theta_max, self.RELIEF_GRID)
        table = np.stack([self.profile(setup, grid, np.full(len(grid), w)) * np.cos(grid)
                          for w in range(self.n_walls)])
        return grid, table

    def state_majority_outputs(self, train, test, train_truth: Mapping[str, np.ndarray],
                               seed: int) -> dict[str, np.ndarray]:
        """Majority truth label of each k-means cell of (sensor, motor), K = 430 as the paper's."""
        from ..states import KMeansStates, sensorimotor_features
        model = KMeansStates(self.oracle_states, seed=seed).fit(
            sensorimotor_features(train))
        return majority_outputs(model.states_, model.transform(sensorimotor_features(test)),
                                np.asarray(train_truth[self.truth_label]), self.oracle_states)
