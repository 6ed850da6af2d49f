"""The ``recorded`` world: a robot's own log, imported (``smcbench import``), with no simulator.

Its steps come from a recorded ROS log resampled onto one step clock (:mod:`smcbench.ros`);
its parameters describe the body the map declared (motor, command and sensor names, ranges)
and how prediction is asked.  Nothing can be simulated, so prediction is scored on *held-out
recorded transitions*: each test episode is cut into windows of ``window`` visible steps
followed by ``max(horizons)`` hidden ones.  At a window's last visible step ``i`` a query asks,
for each horizon ``h``, the outcome (the sensor's codeword, :func:`sensor_outcome`) at step
``i + h`` given the motor state there and the summed command from ``i`` to ``i + h``.  Hidden
steps are in no split, so no query's answer is in the observations a method is given.

Contingency recovery (ARI, AMI) is scored only when the map names a truth topic (the
:attr:`Recorded.truth_label` parameter); without one a record carries no ARI and the world's
headline is the prediction's bits gained over the marginal, pooled over the horizons and
reported apart for the next step and for the k-step horizons (:meth:`Recorded.prediction_metrics`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Iterator, Mapping

import numpy as np

from ..predictor import implied_log_proba
from .base import QuerySet, Rollout, ScoredSteps, World, majority_outputs

#: the query alphabet's column: one sensor codeword per row (the outcomes)
CODEBOOK = "codebook"


def sensor_outcome(sensor: np.ndarray, codebook: np.ndarray) -> np.ndarray:
    """Index of each reading's nearest codeword, each sensor dimension scaled by the codebook's
    spread along it (so that dimensions in different units weigh alike)."""
    c = np.asarray(codebook, np.float64).reshape(len(codebook), -1)
    x = np.asarray(sensor, np.float64).reshape(len(sensor), c.shape[1])
    scale = c.std(axis=0)
    scale[scale == 0] = 1.0
    x, c = x / scale, c / scale
    out = np.empty(len(x), np.int64)
    cc = (c * c).sum(axis=1)
    for a in range(0, len(x), 1 << 16):            # ||x - c||^2 without the constant ||x||^2
        out[a:a + (1 << 16)] = (cc[None, :] - 2.0 * x[a:a + (1 << 16)] @ c.T).argmin(axis=1)
    return out


def quantile_edges(values: np.ndarray, bins: int) -> list[np.ndarray]:
    """Per column of ``values``, the inner edges of ``bins`` equal-count bins (duplicates merged)."""
    x = np.asarray(values, np.float64).reshape(len(values), -1)
    q = np.linspace(0.0, 1.0, bins + 1)[1:-1]
    return [np.unique(np.quantile(x[:, k], q)) if len(x) else np.zeros(0) for k in range(x.shape[1])]


def binned(values: np.ndarray, edges: list[np.ndarray]) -> np.ndarray:
    """(n, columns) bin indices of ``values`` under per-column ``edges``."""
    x = np.asarray(values, np.float64).reshape(len(values), -1)
    if x.shape[1] == 0:
        return np.zeros((len(x), 0), np.int64)
    return np.stack([np.searchsorted(e, x[:, k], side="right") for k, e in enumerate(edges)],
                    axis=1).astype(np.int64)


@dataclass(frozen=True)
class Recorded(World):
    """A recorded dataset's body and prediction settings (written by the importer)."""

    name: ClassVar[str] = "recorded"
    size_unit: ClassVar[str] = "steps"
    #: recorded datasets have their own section of the leaderboard (no benchmark of the
    #: paper's: each is one lab's robot)
    recorded: ClassVar[bool] = True
    #: a log need not carry truth, so the headline is prediction (ARI/AMI are columns)
    headline: ClassVar[str] = "bits_gained"
    headline_range: ClassVar[tuple[float, float]] = (-float("inf"), float("inf"))
    headline_title: ClassVar[str] = "bits gained"
    table_metrics: ClassVar[tuple[tuple[str, str], ...]] = (
        ("bits next step", "bits_gained_next"), ("bits k steps", "bits_gained_k"),
        ("ARI", "ari"), ("AMI", "ami"))

    #: per-step truth label name (the map's truth topic), or "" when none is mapped
    truth_label: str = ""
    #: contingencies given to methods in the known-k track
    contingencies: int = 2
    motor_names: tuple[str, ...] = ("motor",)
    command_names: tuple[str, ...] = ("command",)
    sensor_names: tuple[str, ...] = ("sensor",)
    motor_low: tuple[float, ...] = (0.0,)
    motor_high: tuple[float, ...] = (1.0,)
    #: sensor codewords (the prediction's outcomes) and bins per context dimension
    outcome_bins: int = 16
    context_bins: int = 10
    #: steps ahead that queries ask about, and visible steps before each held-out stretch
    horizons: tuple[int, ...] = (1, 10)
    window: int = 50
    train_steps: int = 0
    test_steps: int = 0
    #: SHA-256 of the log and of the map the instance was imported from (its provenance)
    log_sha256: str = ""
    map_sha256: str = ""

    def validate(self) -> None:
        checks = [("contingencies", self.contingencies >= 1),
                  ("outcome_bins", self.outcome_bins >= 2),
                  ("context_bins", self.context_bins >= 1),
                  ("horizons", len(self.horizons) >= 1 and min(self.horizons) >= 1),
                  ("window", self.window >= 1),
                  ("motor_high", len(self.motor_low) == len(self.motor_high)),
                  ("sensor_names", len(self.sensor_names) >= 1)]
        for key, ok in checks:
            if not ok:
                raise ValueError(f"parameter {key!r} of world 'recorded' is out of range "
                                 f"({key}={getattr(self, key)!r})")

    def not_applicable(self) -> dict[str, str]:
        """``@simulator`` always (a log has no simulator: ``@truth`` is the bits bound where
        truth is mapped); the rows made of the truth when no truth topic is mapped."""
        out = {"@simulator": "a recorded log has no simulator to give the outcomes' "
                             "distribution"}
        if not self.truth_label:
            why = "the map names no truth topic"
            out.update({"@truth": why, "@state-majority": why, "@bound-single-reading": why})
        return out

    # -- no simulator ---------------------------------------------------------------------
    def rollout_batches(self, setup: Mapping[str, np.ndarray], split: str,
                        rng: np.random.Generator) -> Iterator[Rollout]:
        raise ValueError("a 'recorded' dataset cannot be simulated: it is made by "
                         "`smcbench import LOG --map MAP.json --out DIR` (evaluate the folder)")

    def queries(self, setup, train: Rollout, test: Rollout, rng: np.random.Generator) -> QuerySet:
        raise ValueError("a 'recorded' dataset's queries are cut from its log at import "
                         "(see Recorded.held_out)")

    def held_out(self, test: Rollout, codebook: np.ndarray) -> QuerySet:
        """The test split's queries and the windows they are asked on (see the module).

        Each test episode is cut into windows of ``window + max(horizons)`` steps; the first
        ``window`` steps of each are kept (a probe episode of their own, ``t`` from 0) and the
        rest hidden.  A trailing stretch too short for a whole window is kept visible with no
        query.  Returns the queries, with the kept steps as ``probe`` (the whole test split).
        """
        ep = np.asarray(test.obs["episode"], np.int64)
        n = len(ep)
        span, w = self.window + max(self.horizons), self.window
        first = np.r_[True, ep[1:] != ep[:-1]] if n else np.zeros(0, bool)
        start = np.maximum.accumulate(np.where(first, np.arange(n), 0))
        pos = np.arange(n) - start                              # step within its episode
        length = np.bincount(np.cumsum(first) - 1)[np.cumsum(first) - 1] if n else pos
        whole = pos // span < length // span                    # inside a complete window
        keep = ~whole | (pos % span < w)
        block = np.where(whole, pos // span, length // span)
        # probe ids: one per (episode, window), in time order
        key = np.cumsum(first) - 1
        pid = np.unique(np.stack([key, block], 1)[keep], axis=0, return_inverse=True)[1].ravel()
        asked = np.nonzero(whole & (pos % span == w - 1))[0]   # a window's last visible step
        kept_index = np.cumsum(keep) - 1                        # row of each kept step
        hs = np.asarray(self.horizons, np.int64)
        src = np.repeat(asked, len(hs))
        h = np.tile(hs, len(asked))
        dst = src + h
        motor = np.asarray(test.obs["motor"], np.float64).reshape(n, -1)
        command = np.asarray(test.obs["command"], np.float64).reshape(n, -1)
        csum = np.cumsum(command, axis=0)
        target = np.hstack([h[:, None].astype(np.float64), motor[dst], csum[dst] - csum[src]])
        outcome = sensor_outcome(np.asarray(test.obs["sensor"])[dst], codebook)
        obs = {c: np.asarray(v)[keep] for c, v in test.obs.items()}
        obs["episode"] = pid.astype(np.int64)
        first_kept = np.r_[True, pid[1:] != pid[:-1]] if len(pid) else np.zeros(0, bool)
        obs["t"] = (np.arange(len(pid)) - np.maximum.accumulate(
            np.where(first_kept, np.arange(len(pid)), 0))).astype(np.int64)
        obs["command"] = np.where(first_kept[:, None], 0.0, obs["command"].reshape(len(pid), -1))
        probe = Rollout(obs=obs, truth={k: np.asarray(v)[keep] for k, v in test.truth.items()})
        inputs = {"step": kept_index[src].astype(np.int64), "target": target, CODEBOOK: codebook}
        return QuerySet(inputs=inputs, answers={"outcome": outcome}, probe=probe)

    # -- description ------------------------------------------------------------------------
    def description(self) -> dict[str, Any]:
        return {
            "world": self.name,
            "motor_names": list(self.motor_names), "command_names": list(self.command_names),
            "motor_low": list(self.motor_low), "motor_high": list(self.motor_high),
            "sensor_names": list(self.sensor_names),
            "sensor_dtype": "float64",
            "commands": None,  # continuous
            "n_outcomes": self.outcome_bins,
            "horizons": list(self.horizons),
            "query": "codeword (queries.alphabet.codebook) of the sensor reading `target[0]` "
                     "steps after the query's step, given target = [steps ahead, motor state "
                     "there, summed command up to there]",
        }

    @property
    def n_contingencies(self) -> int:
        return self.contingencies

    def split_size(self, split: str) -> int:
        return self.train_steps if split == "train" else self.test_steps

    # -- evaluation ---------------------------------------------------------------------------
    def scored_steps(self, test_truth: Mapping[str, np.ndarray]) -> ScoredSteps:
        """Every kept test step against the mapped truth (none without a truth topic)."""
        if not self.truth_label:
            return ScoredSteps(None, None, 0)
        labels = np.asarray(test_truth[self.truth_label], np.int64)
        return ScoredSteps(np.ones(len(labels), bool), labels, 0)

    def truth_outputs(self, train_truth, test_truth, n_train: int, n_test: int):
        if not self.truth_label:
            return self.structure_free_outputs(n_train, n_test)
        return {"labels_train": np.asarray(train_truth[self.truth_label], np.int64),
                "labels_test": np.asarray(test_truth[self.truth_label], np.int64)}

    def train_samples(self, train) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The train split's transitions built like the queries: (source step, target, dest
        step) for every horizon inside one episode."""
        ep = np.asarray(train.episode)
        n = len(ep)
        motor = np.asarray(train.motor, np.float64).reshape(n, -1)
        csum = np.cumsum(np.asarray(train.command, np.float64).reshape(n, -1), axis=0)
        src, dst, hh = [], [], []
        for h in self.horizons:                         # a few horizons, each vectorised
            i = np.arange(max(n - h, 0))
            ok = ep[i] == ep[i + h]
            src.append(i[ok])
            dst.append(i[ok] + h)
            hh.append(np.full(int(ok.sum()), h))
        src, dst, h = (np.concatenate(x).astype(np.int64) for x in (src, dst, hh))
        target = np.hstack([h[:, None].astype(np.float64), motor[dst], csum[dst] - csum[src]])
        return src, target, dst

    def context(self, target: np.ndarray, edges: list[np.ndarray]) -> np.ndarray:
        """A query's context id: its horizon and the bins of its motor state and command."""
        target = np.asarray(target, np.float64).reshape(len(target), -1)
        h = np.searchsorted(np.asarray(self.horizons, np.float64), target[:, 0])
        cells = np.column_stack([h, binned(target[:, 1:], edges)])
        base = np.array([len(self.horizons)] + [len(e) + 1 for e in edges], np.int64)
        mult = np.cumprod(np.r_[1, base[:-1]])
        return (cells * mult).sum(axis=1).astype(np.int64)

    def implied_log_proba(self, train, test, outputs: Mapping[str, np.ndarray], queries,
                          answers: np.ndarray, alpha: float | str,
                          info: dict | None = None) -> np.ndarray:
        """P(codeword at i + h | contingency at i, horizon, motor and command bins), pooled on
        the train split's own transitions of the query horizons (each one a query like the
        test's, so alpha is chosen on them directly)."""
        src, target, dst = self.train_samples(train)
        edges = quantile_edges(target[:, 1:], self.context_bins)
        codebook = queries.alphabet[CODEBOOK]
        outcome = sensor_outcome(np.asarray(train.sensor)[dst], codebook)
        labels_train = np.asarray(outputs["labels_train"], np.int64)
        labels_test = np.asarray(outputs["labels_test"], np.int64)
        return implied_log_proba(labels_train[src], self.context(target, edges), outcome,
                                 labels_test[queries.step], self.context(queries.target, edges),
                                 answers, queries.n_outcomes, alpha, info)

    def prediction_metrics(self, queries, log_lik: np.ndarray, marginal_log_lik: np.ndarray
                           ) -> dict[str, Any]:
        """The bits gained over the marginal separately for next-step queries (the shortest
        horizon, ``bits_gained_next``) and for the k-step queries (every longer horizon,
        ``bits_gained_k``), beside the pooled ``bits_gained``; ``None`` where a kind has no
        query (a map with one horizon has no k-step queries)."""
        h = np.asarray(queries.target, np.float64).reshape(len(log_lik), -1)[:, 0]
        nxt = h == min(self.horizons)
        out: dict[str, Any] = {}
        for key, sel in (("bits_gained_next", nxt), ("bits_gained_k", ~nxt)):
            out[key] = float((log_lik[sel].mean() - marginal_log_lik[sel].mean()) / np.log(2.0)) \
                if sel.any() else None
        return out

    #: discrete states of the ``@state-majority`` row
    oracle_states: ClassVar[int] = 430

    def state_majority_outputs(self, train, test, train_truth: Mapping[str, np.ndarray],
                               seed: int) -> dict[str, np.ndarray]:
        """Majority truth label of each k-means cell of (sensor, motor), as on the wall."""
        if not self.truth_label:
            return self.structure_free_outputs(len(train), len(test))
        from ..states import KMeansStates, sensorimotor_features
        k = min(self.oracle_states, max(len(train) // 4, 1))
        model = KMeansStates(k, seed=seed).fit(sensorimotor_features(train))
        return majority_outputs(model.states_, model.transform(sensorimotor_features(test)),
                                np.asarray(train_truth[self.truth_label]), k)
