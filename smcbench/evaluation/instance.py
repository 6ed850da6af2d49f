"""One dataset instance as a run of the evaluator reads it: each part read once, when needed.

The observable parts (observations, queries) are what a method's job is built from; the hidden
parts (truth, answers, the evaluator's view of the observations) are read only once every
method run on the instance is done, by :mod:`smcbench.evaluation.scoring`: a private instance
simulates its truth at that moment (:func:`smcbench.dataset.in_memory`).
"""
from __future__ import annotations

import copy
import hashlib
import threading
from functools import cached_property
from typing import Any, Callable, Mapping

import numpy as np

from .. import metrics
from ..dataset import Dataset
from ..observations import Observations, Queries, Truth
from ..worlds.base import ScoredSteps, World
from .outputs import Expected


class Instance:
    """A :class:`~smcbench.dataset.Dataset` with its parts read once (cached properties)."""

    def __init__(self, dataset: Dataset):
        self.dataset = dataset
        self.world: World = dataset.world
        self._marginal: dict[float | str, tuple[float, float]] = {}
        self._scores: dict[tuple[str, str], dict[str, Any]] = {}
        self._references: dict[tuple[str, int], dict[str, Any]] = {}
        self._shared: dict[tuple, Any] = {}
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return f"Instance({self.dataset!r})"

    # -- observable ------------------------------------------------------------------------
    @cached_property
    def train(self) -> Observations:
        return self.dataset.observations("train")

    @cached_property
    def test(self) -> Observations:
        return self.dataset.observations("test")

    @cached_property
    def queries(self) -> Queries:
        return self.dataset.queries()

    @property
    def expected(self) -> Expected:
        """The shapes this instance admits in a method's reply."""
        return Expected(len(self.train), len(self.test), len(self.queries),
                        self.queries.n_outcomes, self.world.map_shape,
                        self.world.pixel_map_shape)

    # -- hidden (read once the methods are done) -------------------------------------------
    @cached_property
    def train_truth(self) -> Truth:
        return self.dataset.truth("train")

    @cached_property
    def test_truth(self) -> Truth:
        return self.dataset.truth("test")

    @cached_property
    def answers(self) -> np.ndarray:
        return self.dataset.answers()

    @cached_property
    def scored(self) -> ScoredSteps:
        """The test steps ARI is computed on, and their labels (the world decides)."""
        return self.world.scored_steps(self.test_truth.steps)

    @cached_property
    def view(self) -> tuple[Observations, Observations]:
        """(train, test) as the evaluator's predictors read them (:meth:`World.evaluator_view`)."""
        return self.world.evaluator_view(self.train, self.test, self.train_truth.setup)

    def marginal(self, alpha: float | str) -> tuple[float, float]:
        """(mean log-likelihood, alpha used) of the marginal predictor: the world's implied
        predictor of outputs that say nothing (one contingency)."""
        ll, used, _ = self.marginal_queries(alpha)
        return ll, used

    def marginal_queries(self, alpha: float | str) -> tuple[float, float, np.ndarray]:
        """:meth:`marginal` and each query's log-likelihood (nats) under the marginal."""
        with self._lock:
            if alpha not in self._marginal:
                train, test = self.view
                info: dict = {}
                lp = self.world.implied_log_proba(
                    train, test, self.world.structure_free_outputs(len(train), len(test)),
                    self.queries, self.answers, alpha, info)
                self._marginal[alpha] = (metrics.mean_log_likelihood(lp), info["alpha"],
                                         np.asarray(lp, np.float64))
            return self._marginal[alpha]

    # -- the evaluator's own repeated work, done once per instance ---------------------------
    def scored_once(self, outputs: Mapping[str, Any], alpha: float | str,
                    compute: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """The metrics of ``outputs``: ``compute()`` the first time these very outputs are scored
        on this instance with this ``alpha``, a copy of them after (scoring is a pure function of
        the instance, the outputs and alpha).  Keyed by the SHA-256 of every output's name,
        type, dtype, shape and bytes, so that only identical outputs share metrics: a reference
        row's two tracks, a shortcut that falls back on saying nothing."""
        key = (outputs_digest(outputs), repr(alpha))
        with self._lock:
            hit = self._scores.get(key)
        if hit is None:
            hit = compute()
            with self._lock:
                self._scores[key] = hit
        return copy.deepcopy(hit)

    def reference_once(self, name: str, seed: int,
                       compute: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """Outputs of a reference row that does not depend on the track: computed for the first
        track, handed to the second (then dropped, so that one instance holds at most one
        pending copy per row and seed)."""
        with self._lock:
            hit = self._references.pop((name, seed), None)
        if hit is not None:
            return hit
        out = compute()
        with self._lock:
            self._references[(name, seed)] = out
        return out

    def observable_once(self, key: tuple, compute: Callable[[], Any]) -> Any:
        """``compute()`` once per ``key`` on this instance, kept while the instance is: the
        evaluator's own pure work on the *observations* that several reference rows repeat (the
        static candidates' fits, which ``@shortcut-static``, ``@shortcut-sensor`` and
        ``@shortcut-static-best`` share).  Never fed by a method's reply: a submitted method runs
        in its own sandbox and sees none of it."""
        with self._lock:
            if key in self._shared:
                return self._shared[key]
        value = compute()
        with self._lock:
            return self._shared.setdefault(key, value)


def outputs_digest(outputs: Mapping[str, Any]) -> str:
    """SHA-256 of a method's checked outputs (names, types, array dtypes, shapes and bytes)."""
    h = hashlib.sha256()
    for name in sorted(outputs):
        value = outputs[name]
        h.update(name.encode() + b"\0")
        if isinstance(value, np.ndarray):
            arr = np.ascontiguousarray(value)
            h.update(f"ndarray {arr.dtype.str} {arr.shape}\0".encode())
            h.update(arr.view(np.uint8).reshape(-1).data if arr.size else b"")
        else:
            h.update(f"{type(value).__name__} {value!r}\0".encode())
    return h.hexdigest()
