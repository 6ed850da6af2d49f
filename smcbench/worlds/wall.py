"""World 1, "discovering the environment": a rotating distance sensor in front of a moving wall.

One motor sets the sensor's angle theta in [-theta_max, theta_max]; the sensor reads the distance
to a flat wall along its ray, ``min(d / cos(theta), s_max)``.  The wall stands at one of
``n_walls`` distances and jumps, rarely, to another.  Each wall position is an environmental
state, and so a contingency: a one-dimensional manifold in the (sensor, motor) space.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Iterator, Mapping

import numpy as np

from ..predictor import implied_log_proba
from .base import QuerySet, Rollout, World, majority_outputs
from .policies import Babbling

#: the probability mass a noise-free simulator leaves to every outcome bin together, so that its
#: predictive distribution never says log 0
SIMULATOR_FLOOR = 1e-9


@dataclass(frozen=True)
class Wall(World):
    """Parameters of the wall world (defaults reproduce the paper's figure; see PITFALLS)."""

    name: ClassVar[str] = "wall"
    truth_label: ClassVar[str] = "wall"
    query_needs: ClassVar[dict[str, tuple[str, ...]] | None] = {"test": ("obs.episode",)}
    size_unit: ClassVar[str] = "steps"
    quick_overrides: ClassVar[dict[str, Any]] = {
        "train_steps": 24000, "test_steps": 8000, "episode_steps": 4000, "n_queries": 2000,
        "n_walls": 5, "p_env": 0.002}
    transition_label: ClassVar[str] = r"$P(X_q \mid X_p)$, transition probability (log scale)"
    #: motor-angle bins of the implied predictor's context
    context_bins: ClassVar[int] = 20
    #: discrete states of the ``@oracle`` row (the paper's K)
    oracle_states: ClassVar[int] = 430
    #: the query design: probe episodes of ``probe_steps`` steps, the wall fixed and the motor
    #: babbling inside a window of ``probe_window`` rad; ``queries_per_probe`` targets, each at
    #: least ``probe_margin`` rad outside the window, asked at the probe's last step
    probe_steps: ClassVar[int] = 20
    probe_window: ClassVar[float] = 0.2
    probe_margin: ClassVar[float] = 0.3
    queries_per_probe: ClassVar[int] = 10
    #: step lags of the counterfactual train pairs that choose the implied predictor's alpha
    pair_lags: ClassVar[tuple[int, ...]] = (-20, -10, -5, 5, 10, 20)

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
            ("theta_max", 2 * self.theta_max > self.probe_window + 2 * self.probe_margin),
        ]
        for key, ok in checks:
            if not ok:
                raise ValueError(f"parameter {key!r} of world 'wall' is out of range "
                                 f"({key}={getattr(self, key)!r}; steps must be whole episodes)")

    # -- physics -----------------------------------------------------------------------------
    @property
    def distances(self) -> np.ndarray:
        return np.linspace(self.d_min, self.d_max, self.n_walls)

    def sense(self, theta: np.ndarray, wall: np.ndarray) -> np.ndarray:
        """Distance read along the ray: ``min(d / cos(theta), s_max)``."""
        return np.minimum(self.distances[wall] / np.cos(theta), self.s_max)

    def reading(self, setup: Mapping[str, np.ndarray], theta: np.ndarray, wall: np.ndarray,
                rng: np.random.Generator | None = None) -> np.ndarray:
        """What the sensor reads at ``theta`` facing ``wall`` in this instance (``setup``), with
        the sensor's noise drawn from ``rng`` (none when ``rng`` is None): the one entry point
        of the queries and the probe episodes into the physics."""
        return self.sense(theta, wall)

    def mean_reading(self, setup: Mapping[str, np.ndarray], theta: np.ndarray,
                     wall: np.ndarray) -> np.ndarray:
        """The noise-free distance along the ray before saturation (``d / cos(theta)``)."""
        return self.distances[wall] / np.cos(theta)

    def reading_log_proba(self, setup: Mapping[str, np.ndarray], theta: np.ndarray,
                          wall: np.ndarray) -> np.ndarray:
        """log P(outcome bin | theta, wall), (n, n_outcome_bins): the sensor's own predictive
        distribution.  A reading is ``min(mean + N(0, noise_sd^2), s_max)``, so each bin's
        probability is the normal mass between its boundaries (the last bin: at or beyond
        ``s_max``); a noise-free sensor is a point mass on the true bin.  Floored at
        :data:`SIMULATOR_FLOOR` so that no outcome has log 0."""
        sd = float(getattr(self, "noise_sd", 0.0))
        if sd > 0:
            from scipy.special import ndtr
            cuts = np.r_[-np.inf, self.outcome_edges()[1:-1], self.s_max, np.inf]
            mean = self.mean_reading(setup, theta, wall)
            p = np.diff(ndtr((cuts[None, :] - mean[:, None]) / sd), axis=1)
        else:
            p = np.zeros((len(theta), self.n_outcome_bins))
            p[np.arange(len(theta)), self.outcome_bin(self.reading(setup, theta, wall))] = 1.0
        return np.log((1.0 - SIMULATOR_FLOOR) * p + SIMULATOR_FLOOR / self.n_outcome_bins)

    def outcome_edges(self) -> np.ndarray:
        """Edges of the fixed sensor bins of the prediction task; the last bin is saturation."""
        return np.linspace(self.d_min, self.s_max, self.n_outcome_bins)

    def outcome_bin(self, reading: np.ndarray) -> np.ndarray:
        edges = self.outcome_edges()
        inner = np.clip(np.searchsorted(edges, reading, side="right") - 1, 0, len(edges) - 2)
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
            yield self._episodes(first, min(per, n_ep - first), block_rng)

    def _episodes(self, first: int, n_ep: int, rng: np.random.Generator) -> Rollout:
        """Episodes ``first .. first + n_ep - 1``, vectorised over episodes and steps."""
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
            "sensor": self.sense(theta, wall)[:, None],
        }
        return Rollout(obs=obs, truth={"wall": wall.astype(np.int64)})

    def queries(self, setup: Mapping[str, np.ndarray], train: Rollout, test: Rollout,
                rng: np.random.Generator) -> QuerySet:
        """"What will I sense if I turn to theta*?", asked at the last step of probe episodes.

        A probe episode lasts ``probe_steps`` steps (its wall moving as in any episode) while
        the motor babbles inside a random window of ``probe_window`` rad; each of its
        ``queries_per_probe`` targets is drawn uniformly from the angles at least
        ``probe_margin`` rad outside the window, and answered for the wall of the last step.  The
        probe never reads near theta*, so the answer lies only on other episodes' readings of
        the same wall: reaching it takes knowing which contingency the probe is in.
        """
        per = self.queries_per_probe
        n_probe = -(-self.n_queries // per)
        probe, wall, low = self.probe_episodes(setup, int(test.obs["episode"].max()) + 1,
                                               n_probe, rng)
        target = self.outside_window(low, rng.random((n_probe, per))).ravel()[: self.n_queries]
        who = np.repeat(np.arange(n_probe), per)[: self.n_queries]
        step = len(test.obs["episode"]) + (who + 1) * self.probe_steps - 1
        reading = self.reading(setup, target, wall[who], rng)
        inputs = {"step": step.astype(np.int64), "target": target[:, None],
                  "outcome_edges": self.outcome_edges()}
        return QuerySet(inputs=inputs, answers={"outcome": self.outcome_bin(reading)}, probe=probe)

    def probe_episodes(self, setup: Mapping[str, np.ndarray], first: int, n_probe: int,
                       rng: np.random.Generator) -> tuple[Rollout, np.ndarray, np.ndarray]:
        """``n_probe`` probe episodes (ids from ``first``), the wall at each one's last step,
        and their windows' starts."""
        n, w = self.probe_steps, self.probe_window
        low = rng.uniform(-self.theta_max, self.theta_max - w, n_probe)
        offset = Babbling(p_move=self.p_motor, step_sd=self.step_sd).trajectory(
            n_probe, n, 0.0, w, rng)
        theta = (low[:, None] + offset).ravel()
        # the wall moves as in every episode (rarely, in the standard datasets)
        jumps = rng.random((n_probe, n)) < self.p_env
        jumps[:, 0] = False
        moves = rng.integers(1, self.n_walls, (n_probe, n)) * jumps
        walls = (rng.integers(0, self.n_walls, n_probe)[:, None] + np.cumsum(moves, axis=1)
                 ) % self.n_walls
        wall, walls = walls[:, -1], walls.ravel()
        obs = {
            "t": np.tile(np.arange(n, dtype=np.int64), n_probe),
            "episode": np.repeat(np.arange(first, first + n_probe, dtype=np.int64), n),
            "motor": theta[:, None],
            "command": np.diff(theta.reshape(n_probe, n), axis=1, prepend=theta[::n, None]
                               ).reshape(-1, 1),
            "sensor": self.reading(setup, theta, walls, rng)[:, None],
        }
        return Rollout(obs=obs, truth={"wall": walls.astype(np.int64)}), wall, low

    def outside_window(self, low: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Angles uniform (``u`` in [0, 1), one row per window) over the motor range at least
        ``probe_margin`` outside each window ``[low, low + probe_window]``."""
        m, t = self.probe_margin, self.theta_max
        left = np.maximum(0.0, low - m + t)                       # length of [-t, low - m]
        right = np.maximum(0.0, t - (low + self.probe_window + m))
        x = u * (left + right)[:, None]
        return np.where(x < left[:, None], -t + x,
                        (low + self.probe_window + m)[:, None] + x - left[:, None])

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
        of the query's step (train samples: every train step).  Alpha is chosen on
        counterfactual train pairs built like the queries (:meth:`counterfactual_pairs`)."""
        motor = train.motor.reshape(-1)
        return implied_log_proba(
            np.asarray(outputs["labels_train"]), self.motor_context(motor),
            self.outcome_bin(train.sensor.reshape(-1)),
            np.asarray(outputs["labels_test"])[queries.step], self.motor_context(queries.target),
            answers, queries.n_outcomes, alpha, info,
            pairs=self.counterfactual_pairs(train.episode, motor))

    def counterfactual_pairs(self, episode: np.ndarray, motor: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
        """Train queries like the test ones: (source, dest) steps of one episode ``pair_lags``
        apart whose angles differ by at least ``probe_margin`` ("from here, what at dest's
        angle?"; the wall rarely moves within a lag)."""
        n = len(episode)
        idx = np.arange(n)
        source = np.concatenate([idx] * len(self.pair_lags))
        dest = np.concatenate([idx + lag for lag in self.pair_lags])
        ok = (dest >= 0) & (dest < n)
        source, dest = source[ok], dest[ok]
        ok = (episode[source] == episode[dest]) & (np.abs(motor[source] - motor[dest])
                                                   >= self.probe_margin)
        return source[ok], dest[ok]

    def simulator_log_proba(self, setup_truth: Mapping[str, np.ndarray], queries, test,
                            test_truth) -> np.ndarray:
        """The sensor's distribution at each target, facing the wall of the query's step."""
        wall = np.asarray(test_truth.steps["wall"])[queries.step]
        return self.reading_log_proba(setup_truth, queries.target.reshape(-1), wall)

    def oracle_outputs(self, train, test, train_truth: Mapping[str, np.ndarray],
                       seed: int) -> dict[str, np.ndarray]:
        """Majority truth label of each k-means cell of (sensor, motor), K = 430 as the paper's."""
        from ..states import KMeansStates, sensorimotor_features
        model = KMeansStates(self.oracle_states, seed=seed).fit(
            sensorimotor_features(train))
        return majority_outputs(model.states_, model.transform(sensorimotor_features(test)),
                                np.asarray(train_truth[self.truth_label]), self.oracle_states)
