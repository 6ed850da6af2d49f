"""Exploration policies: how the naive agent moves its motors (the paper uses motor babbling).

A policy is a frozen dataclass with a ``trajectory`` method that returns the motor states of
whole episodes at once, drawn from a ``numpy.random.Generator``.  Worlds choose a policy by name
(their ``policy`` parameter), so other exploration strategies can be added here without touching
the worlds' physics.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def fold(x: np.ndarray, low: float, high: float) -> np.ndarray:
    """Fold an unbounded walk into [low, high] by reflection at both limits.

    Reflecting each step at the limits is the same as folding the free walk with period
    ``2 (high - low)``; for symmetric steps both processes have the same law.
    """
    span = high - low
    z = np.mod(x - low, 2.0 * span)
    return low + np.where(z > span, 2.0 * span - z, z)


@dataclass(frozen=True)
class Babbling:
    """Motor babbling: each step the motor moves with probability ``p_move`` by N(0, ``step_sd``)."""

    p_move: float = 0.5
    step_sd: float = 0.2

    def trajectory(self, n_episodes: int, n_steps: int, low: float, high: float,
                   rng: np.random.Generator) -> np.ndarray:
        """Return motor states of shape (n_episodes, n_steps), reflected at the limits."""
        start = rng.uniform(low, high, n_episodes)
        moves = rng.random((n_episodes, n_steps)) < self.p_move
        moves[:, 0] = False
        steps = rng.normal(0.0, self.step_sd, (n_episodes, n_steps)) * moves
        return fold(start[:, None] + np.cumsum(steps, axis=1), low, high)


@dataclass(frozen=True)
class Tour:
    """Visit every position of a grid once, in a uniformly random order (one permutation per episode)."""

    def trajectory(self, n_episodes: int, n_positions: int,
                   rng: np.random.Generator) -> np.ndarray:
        """Return position indices of shape (n_episodes, n_positions)."""
        return rng.permuted(np.tile(np.arange(n_positions), (n_episodes, 1)), axis=1)


@dataclass(frozen=True)
class LocalWalk:
    """A random walk on a grid by steps of at most ``max_step`` in each axis, reflected at the edges.

    A real agent cannot jump anywhere: consecutive readings then overlap, and a scene is seen
    only along the walk.
    """

    max_step: int = 3

    def trajectory(self, n_episodes: int, n_steps: int, side: int,
                   rng: np.random.Generator) -> np.ndarray:
        """Return position indices (y * side + x) of shape (n_episodes, n_steps)."""
        start = rng.integers(0, side, (n_episodes, 1, 2))
        steps = rng.integers(-self.max_step, self.max_step + 1, (n_episodes, n_steps, 2))
        steps[:, 0] = 0
        xy = fold(start + np.cumsum(steps, axis=1), 0, side - 1).astype(np.int64)
        return xy[..., 1] * side + xy[..., 0]


@dataclass(frozen=True)
class Saccades:
    """Random saccades: each step one of the commands that keep the camera inside, uniformly."""

    def trajectory(self, n_episodes: int, n_steps: int, commands: np.ndarray, low: np.ndarray,
                   high: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Return (positions (E, n, 2), command index (E, n); -1 at the first step).

        The set of valid saccades depends on the current position, so the walk is sequential in
        time; it is vectorised over episodes (one iteration per saccade, not per step).
        """
        pos = np.empty((n_episodes, n_steps, 2), dtype=np.int64)
        cmd = np.full((n_episodes, n_steps), -1, dtype=np.int64)
        pos[:, 0] = rng.integers(low, high + 1, size=(n_episodes, 2))
        u = rng.random((n_episodes, n_steps))
        for i in range(1, n_steps):
            target = pos[:, i - 1, None, :] + commands[None, :, :]            # (E, Q, 2)
            valid = np.all((target >= low) & (target <= high), axis=2)        # (E, Q)
            counts = valid.sum(axis=1)
            # pick the floor(u * count)-th valid command of each episode
            rank = np.minimum((u[:, i] * counts).astype(np.int64), counts - 1)
            choice = np.argmax(np.cumsum(valid, axis=1) > rank[:, None], axis=1)
            cmd[:, i] = choice
            pos[:, i] = target[np.arange(n_episodes), choice]
        return pos, cmd


POLICIES = {"babbling": Babbling, "tour": Tour, "local": LocalWalk, "saccades": Saccades}
