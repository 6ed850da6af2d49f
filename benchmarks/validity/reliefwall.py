"""Prototype of the redesigned wall world: each wall position is a random smooth relief.

The reading along the ray at angle theta is ``clip((d_w + h_w(theta)) / cos(theta) + noise, s_lo,
s_max)`` (``h = 0``: today's flat wall ``d / cos(theta)``), with
``d_w`` the wall's base distance (evenly spaced, as today) and ``h_w`` a random smooth function
drawn per wall from the setup generator (random Fourier features of a squared-exponential
Gaussian process with standard deviation ``relief_sd`` and length scale ``relief_scale`` rad).
With ``relief_sd`` larger than the spacing of the base distances the walls' reading curves cross
and interleave, and no few-parameter family describes them.

Use :func:`install` to register it as the ``wall`` world in this process only (the package is
not modified): ``smcbench.spec.resolve("wall", overrides)`` then accepts the new parameters.
It inherits the wall's evaluator methods: the implied predictor (motor-angle context, this
class's ``outcome_bin``), the scored steps (truth column ``wall``) and the ``@oracle`` row.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Iterator, Mapping

import numpy as np

from smcbench import worlds
from smcbench.worlds.base import QuerySet, Rollout
from smcbench.worlds.policies import Babbling
from smcbench.worlds.wall import Wall


@dataclass(frozen=True)
class ReliefWall(Wall):
    """The wall world with a random smooth relief per wall position (``relief_sd = 0``: flat)."""

    name: ClassVar[str] = "wall"

    d_min: float = 1.0
    d_max: float = 2.0
    s_max: float = 5.0
    relief_sd: float = 0.25
    relief_scale: float = 0.15
    relief_features: int = 64
    noise_sd: float = 0.0
    s_lo: float = 0.05

    # -- setup: the reliefs -------------------------------------------------------------------
    def setup(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Random Fourier features of each wall's relief: frequencies, phases, weights."""
        n, j = self.n_walls, self.relief_features
        return {"freq": rng.normal(0.0, 1.0 / self.relief_scale, (n, j)),
                "phase": rng.uniform(0.0, 2 * np.pi, (n, j)),
                "weight": rng.normal(0.0, 1.0, (n, j)) * np.sqrt(2.0 / j)}

    def profile(self, setup: Mapping[str, np.ndarray], theta: np.ndarray,
                wall: np.ndarray) -> np.ndarray:
        """Noise-free distance along the ray (before clipping): (base distance + relief) / cos."""
        theta = np.asarray(theta, np.float64)
        wall = np.asarray(wall, np.int64)
        out = np.empty(theta.shape)
        for w in range(self.n_walls):                 # n_walls vectorised passes, not per step
            sel = wall == w
            if sel.any():
                arg = theta[sel, None] * setup["freq"][w] + setup["phase"][w]
                out[sel] = self.distances[w] + self.relief_sd * (np.cos(arg) @ setup["weight"][w])
        return out / np.cos(theta)

    def curves(self, setup: Mapping[str, np.ndarray], theta: np.ndarray) -> np.ndarray:
        """(len(theta), n_walls): every wall's clipped noise-free reading at each angle."""
        th = np.asarray(theta, np.float64).ravel()
        return np.stack([np.clip(self.profile(setup, th, np.full(len(th), w)), self.s_lo, self.s_max)
                         for w in range(self.n_walls)], axis=1)

    def sense_setup(self, setup, theta, wall, rng=None) -> np.ndarray:
        s = self.profile(setup, theta, wall)
        if self.noise_sd > 0 and rng is not None:
            s = s + rng.normal(0.0, self.noise_sd, s.shape)
        return np.clip(s, self.s_lo, self.s_max)

    def outcome_edges(self) -> np.ndarray:
        lo = max(self.s_lo, self.d_min - 3 * self.relief_sd)
        hi = self.s_max
        return np.linspace(lo, hi, self.n_outcome_bins)

    def outcome_bin(self, reading: np.ndarray) -> np.ndarray:
        edges = self.outcome_edges()
        return np.clip(np.searchsorted(edges, reading, side="right") - 1, 0,
                       self.n_outcome_bins - 1).astype(np.int64)

    # -- generation -----------------------------------------------------------------------------
    def rollout_batches(self, setup, split, rng) -> Iterator[Rollout]:
        n_ep, n = self.split_size(split) // self.episode_steps, self.episode_steps
        per = max(1, self.BLOCK_STEPS // n)
        starts = list(range(0, n_ep, per))
        streams = [rng] + rng.spawn(len(starts) - 1)
        for first, block_rng in zip(starts, streams):
            yield self._relief_episodes(setup, first, min(per, n_ep - first), block_rng)

    def _relief_episodes(self, setup, first: int, n_ep: int, rng: np.random.Generator) -> Rollout:
        n = self.episode_steps
        policy = Babbling(p_move=self.p_motor, step_sd=self.step_sd)
        theta = policy.trajectory(n_ep, n, -self.theta_max, self.theta_max, rng)
        command = np.diff(theta, axis=1, prepend=theta[:, :1])
        jumps = rng.random((n_ep, n)) < self.p_env
        jumps[:, 0] = False
        offsets = rng.integers(1, self.n_walls, (n_ep, n)) * jumps
        start = rng.integers(0, self.n_walls, n_ep)
        wall = (start[:, None] + np.cumsum(offsets, axis=1)) % self.n_walls
        theta, command, wall = theta.ravel(), command.ravel(), wall.ravel()
        clean = np.clip(self.profile(setup, theta, wall), self.s_lo, self.s_max)
        sensor = self.sense_setup(setup, theta, wall, rng)
        obs = {"t": np.tile(np.arange(n, dtype=np.int64), n_ep),
               "episode": np.repeat(np.arange(first, first + n_ep, dtype=np.int64), n),
               "motor": theta[:, None], "command": command[:, None], "sensor": sensor[:, None]}
        return Rollout(obs=obs, truth={"wall": wall.astype(np.int64), "clean": clean})

    def queries(self, setup, train: Rollout, test: Rollout, rng: np.random.Generator) -> QuerySet:
        walls = test.truth["wall"]
        step = np.sort(rng.integers(0, len(walls), self.n_queries))
        target = rng.uniform(-self.theta_max, self.theta_max, self.n_queries)
        reading = self.sense_setup(setup, target, walls[step], rng)
        inputs = {"step": step.astype(np.int64), "target": target[:, None],
                  "outcome_edges": self.outcome_edges()}
        return QuerySet(inputs=inputs, answers={"outcome": self.outcome_bin(reading)})

    def setup_truth(self, setup):
        return {k: np.asarray(v) for k, v in setup.items()}


def install() -> None:
    """Register :class:`ReliefWall` as this process's ``wall`` world (nothing is written).

    The paper's worlds cannot be replaced through the ``smcbench.worlds`` entry points, so the
    registry's built-in table is changed, in this process only.
    """
    worlds.BUILT_IN["wall"] = ReliefWall


def bayes_single_reading(world: ReliefWall, setup: Mapping[str, np.ndarray], motor: np.ndarray,
                         sensor: np.ndarray) -> np.ndarray:
    """Bayes-optimal wall of each step from its own (sensor, motor) reading.

    Walls are a priori uniform (the jump chain is symmetric and starts uniform) and independent
    of the angle, so the posterior is the reading's likelihood under each wall's curve: Gaussian
    with the world's noise (the nearest curve when noise-free); a clipped reading's likelihood is
    the tail mass beyond the clip.
    """
    from scipy.stats import norm
    th, s = np.asarray(motor, np.float64).ravel(), np.asarray(sensor, np.float64).ravel()
    out = np.empty(len(th), np.int64)
    for a in range(0, len(th), 1 << 16):
        g = np.stack([world.profile(setup, th[a:a + (1 << 16)], np.full(len(th[a:a + (1 << 16)]), w))
                      for w in range(world.n_walls)], axis=1)
        x = s[a:a + (1 << 16), None]
        if world.noise_sd <= 0:
            out[a:a + len(x)] = np.abs(np.clip(g, world.s_lo, world.s_max) - x).argmin(axis=1)
            continue
        sd = world.noise_sd
        ll = norm.logpdf(x, g, sd)
        ll = np.where(x >= world.s_max, norm.logsf(world.s_max, g, sd), ll)
        ll = np.where(x <= world.s_lo, norm.logcdf(world.s_lo, g, sd), ll)
        out[a:a + len(x)] = ll.argmax(axis=1)
    return out
