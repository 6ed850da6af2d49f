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


@dataclass(frozen=True)
class Wall(World):
    """Parameters of the wall world (defaults reproduce the paper's figure; see PITFALLS)."""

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
        """"What will I sense if I turn to theta*?", from random test steps, theta* uniform."""
        walls = test.truth["wall"]
        step = np.sort(rng.integers(0, len(walls), self.n_queries))
        target = rng.uniform(-self.theta_max, self.theta_max, self.n_queries)
        reading = self.sense(target, walls[step])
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

    def state_majority_outputs(self, train, test, train_truth: Mapping[str, np.ndarray],
                               seed: int) -> dict[str, np.ndarray]:
        """Majority truth label of each k-means cell of (sensor, motor), K = 430 as the paper's."""
        from ..states import KMeansStates, sensorimotor_features
        model = KMeansStates(self.oracle_states, seed=seed).fit(
            sensorimotor_features(train))
        return majority_outputs(model.states_, model.transform(sensorimotor_features(test)),
                                np.asarray(train_truth[self.truth_label]), self.oracle_states)
