"""A world of its own, for the test that a new world needs one module and one spec file.

A pointer turned by one motor over a dial; the dial's scale (the hidden environment state, one
of ``n_scales``) sets how the reading grows with the angle, and changes rarely.  Nothing in
smcbench knows this world: it is registered through the ``smcbench.worlds`` entry point.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np

from smcbench.predictor import implied_log_proba
from smcbench.worlds.base import QuerySet, Rollout, World, majority_outputs


@dataclass(frozen=True)
class Dial(World):
    """Parameters of the dial world."""

    name: ClassVar[str] = "dial"
    truth_label: ClassVar[str] = "scale"
    size_unit: ClassVar[str] = "steps"

    n_scales: int = 3
    train_steps: int = 6000
    test_steps: int = 3000
    episode_steps: int = 1500
    p_switch: float = 0.005
    n_queries: int = 600
    n_bins: int = 12

    def validate(self) -> None:
        for key, ok in (("n_scales", self.n_scales >= 2), ("n_bins", self.n_bins >= 2),
                        ("train_steps", self.train_steps % self.episode_steps == 0),
                        ("test_steps", self.test_steps % self.episode_steps == 0)):
            if not ok:
                raise ValueError(f"parameter {key!r} of world 'dial' is out of range")

    def split_size(self, split: str) -> int:
        return self.train_steps if split == "train" else self.test_steps

    def reading(self, theta: np.ndarray, scale: np.ndarray) -> np.ndarray:
        return (1.0 + scale) * theta

    def outcome_bin(self, reading: np.ndarray) -> np.ndarray:
        edges = np.linspace(-self.n_scales, self.n_scales, self.n_bins + 1)[1:-1]
        return np.searchsorted(edges, np.asarray(reading).reshape(-1)).astype(np.int64)

    def context(self, theta: np.ndarray) -> np.ndarray:
        return np.searchsorted(np.linspace(-1, 1, 9)[1:-1], np.asarray(theta).reshape(-1))

    def rollout(self, setup: Mapping[str, np.ndarray], split: str,
                rng: np.random.Generator) -> Rollout:
        n, m = self.split_size(split), self.episode_steps
        theta = np.clip(np.cumsum(rng.normal(0, 0.2, n)), -1, 1)
        episode = np.repeat(np.arange(n // m, dtype=np.int64), m)
        t = np.tile(np.arange(m, dtype=np.int64), n // m)
        command = np.diff(theta, prepend=theta[0])
        command[t == 0] = 0.0
        scale = (rng.integers(0, self.n_scales) + np.cumsum(rng.random(n) < self.p_switch)) % self.n_scales
        obs = {"t": t, "episode": episode, "motor": theta[:, None], "command": command[:, None],
               "sensor": self.reading(theta, scale)[:, None]}
        return Rollout(obs=obs, truth={"scale": scale.astype(np.int64)})

    def queries(self, setup: Mapping[str, np.ndarray], train: Rollout, test: Rollout,
                rng: np.random.Generator) -> QuerySet:
        step = np.sort(rng.integers(0, test.n_steps, self.n_queries))
        target = rng.uniform(-1, 1, self.n_queries)
        answer = self.outcome_bin(self.reading(target, test.truth["scale"][step]))
        return QuerySet(inputs={"step": step.astype(np.int64), "target": target[:, None]},
                        answers={"outcome": answer})

    def description(self) -> dict[str, Any]:
        return {"world": self.name, "motor_names": ["theta"], "motor_low": [-1.0],
                "motor_high": [1.0], "sensor_names": ["reading"], "sensor_dtype": "float64",
                "commands": None, "n_outcomes": self.n_bins,
                "query": "bin of the reading after turning to `target`"}

    @property
    def n_contingencies(self) -> int:
        return self.n_scales

    def implied_log_proba(self, train, test, outputs, queries, answers, alpha, info=None):
        return implied_log_proba(
            np.asarray(outputs["labels_train"]), self.context(train.motor),
            self.outcome_bin(train.sensor), np.asarray(outputs["labels_test"])[queries.step],
            self.context(queries.target), answers, queries.n_outcomes, alpha, info)

    def state_majority_outputs(self, train, test, train_truth, seed):
        states = [np.clip(((o.sensor[:, 0] + self.n_scales) * 8).astype(np.int64), 0, 16 * self.n_scales)
                  for o in (train, test)]
        return majority_outputs(*states, np.asarray(train_truth["scale"]), 16 * self.n_scales + 1)
