"""The shared World protocol: what every simulated world provides to the dataset generator.

A world is a frozen dataclass of explicit parameters.  Generating a dataset instance is three
seeded steps, each a pure function of its inputs:

1. ``setup(rng)`` draws what is fixed for the whole instance and shared by its splits (for
   example the objects' textures);
2. ``rollout(setup, split, rng)`` simulates all episodes of one split, vectorised;
   ``rollout_batches`` yields the same split as consecutive blocks of whole episodes, so a
   long split streams to disk in bounded memory (its concatenation is ``rollout``);
3. ``queries(setup, train, test, rng)`` draws counterfactual prediction queries and answers
   them with the simulator (inputs are observable, answers are truth); the queries are asked
   on probe episodes it simulates and appends to the test split (:class:`QuerySet`).

A world also owns everything about it that the evaluator, the leaderboard and the figures need
(the second half of :class:`World`): which truth labels are scored and which steps are excluded,
how a method's partition implies a prediction for its queries, the structure-free outputs of the
reference rows, its headline metric.  Nothing outside ``worlds/`` asks a world for its name.

Worlds know nothing about files: they return plain arrays in a :class:`Rollout`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar, Iterator, Mapping

import numpy as np

#: Observation columns every world fills, one row per step, in this order.
OBS_COLUMNS = ("t", "episode", "motor", "command", "sensor")


@dataclass(frozen=True)
class Rollout:
    """The episodes of one split as columns of arrays.

    ``obs`` holds what the agent experiences (``t``, ``episode``, ``motor``, ``command``,
    ``sensor``); ``truth`` the hidden per-step labels; ``episode_truth`` hidden labels with one
    row per episode (for example the object positions of a scene).  ``command[i]`` is the motor
    displacement that led to step ``i`` (zero at an episode's first step).
    """

    obs: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]
    episode_truth: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.obs["t"].shape[0])

    @staticmethod
    def concat(parts: list["Rollout"]) -> "Rollout":
        """One rollout from consecutive blocks (columns concatenated in order)."""
        if len(parts) == 1:
            return parts[0]
        return Rollout(*(concat_columns([getattr(p, key) for p in parts])
                         for key in ("obs", "truth", "episode_truth")))


def concat_columns(blocks: list[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Columns of consecutive row blocks joined in order (a single block is returned as is)."""
    if len(blocks) == 1:
        return dict(blocks[0])
    return {c: np.concatenate([b[c] for b in blocks]) for c in blocks[0]}


@dataclass(frozen=True)
class QuerySet:
    """Counterfactual prediction queries: observable ``inputs``, hidden ``answers``.

    ``inputs["step"]`` indexes the test split's steps and ``inputs["target"]`` is the world
    specific question (a target motor state, a displacement, a saccade and field); any other
    input describes the outcome alphabet (sensor bin edges, known patches, a codebook).
    ``answers["outcome"]`` is the true outcome index per query.

    No query's answer may be recoverable from the observations a method is given.  So queries
    are asked on *probe episodes*: short extra episodes drawn from the query stream (``probe``)
    and appended to the test split after its own episodes (episode ids continuing theirs), in
    which the queried destination is never visited (and, where a probe shows a fresh scene, is
    visited nowhere else either).  A query's step is the probe step the method labels; what it
    predicts the destination's outcome from is the contingency it recognises in the probe.
    """

    inputs: dict[str, np.ndarray]
    answers: dict[str, np.ndarray]
    #: the probe episodes, appended to the test split (None: the queries ask about test steps)
    probe: Rollout | None = None


@dataclass(frozen=True)
class ScoredSteps:
    """Which test steps contingency recovery is scored on, and their truth labels.

    ``mask`` and ``labels`` are None for a world without per-step truth (its contingencies are
    scored another way, see :meth:`World.extra_metrics`); ``excluded`` counts the steps that
    belong to no single contingency and are left out.
    """

    mask: np.ndarray | None
    labels: np.ndarray | None
    excluded: int = 0


class World:
    """Base class of the worlds; subclasses are frozen dataclasses."""

    name: ClassVar[str] = ""
    #: Hidden per-step label that contingency recovery is scored against.
    truth_label: ClassVar[str] = ""
    #: What ``queries`` reads of each split, as ``"part.column"`` (``part``: obs, truth,
    #: episode_truth); None means everything.  The generator keeps only these columns of a
    #: streamed split in memory.
    query_needs: ClassVar[dict[str, tuple[str, ...]] | None] = None

    # -- the three generation steps -------------------------------------------------------
    def setup(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Draw what all splits of one dataset instance share (default: nothing)."""
        return {}

    def rollout(self, setup: Mapping[str, np.ndarray], split: str,
                rng: np.random.Generator) -> Rollout:
        """The whole split in memory (the concatenation of :meth:`rollout_batches`)."""
        return Rollout.concat(list(self.rollout_batches(setup, split, rng)))

    def rollout_batches(self, setup: Mapping[str, np.ndarray], split: str,
                        rng: np.random.Generator) -> Iterator[Rollout]:  # pragma: no cover
        """Yield the split as consecutive blocks of whole episodes (episode ids global)."""
        yield self.rollout(setup, split, rng)

    def queries(self, setup: Mapping[str, np.ndarray], train: Rollout, test: Rollout,
                rng: np.random.Generator) -> QuerySet:  # pragma: no cover - abstract
        """Counterfactual queries and their probe episodes (see :class:`QuerySet`); ``step``
        counts the test split's steps first, then the probe's."""
        raise NotImplementedError

    def simulator_log_proba(self, setup_truth: Mapping[str, np.ndarray], queries, test,
                            test_truth) -> np.ndarray | None:
        """The world's own predictive distribution of each query's outcome given the hidden
        state, ``(n_queries, n_outcomes)`` log-probabilities (the ``@simulator`` row, the
        entropy floor of the prediction task); None if the world cannot say.

        ``queries`` are the :class:`~smcbench.observations.Queries`, ``test`` the test split's
        observations (the evaluator's view) and ``test_truth`` its
        :class:`~smcbench.observations.Truth`.
        """
        return None

    def static_truth(self) -> dict[str, np.ndarray]:
        """Hidden structure that is the same for every step (default: none)."""
        return {}

    def setup_truth(self, setup: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """What of the instance's setup is hidden truth worth logging, as one table (default: none)."""
        return {}

    # -- description ------------------------------------------------------------------------
    def description(self) -> dict[str, Any]:  # pragma: no cover - abstract
        """What a naive agent may know of its body: shapes, dtypes, the command set."""
        raise NotImplementedError

    @property
    def n_contingencies(self) -> int:  # pragma: no cover - abstract
        """Number of hidden contingencies given to methods in the known-k track."""
        raise NotImplementedError

    def split_size(self, split: str) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- parameters -------------------------------------------------------------------------
    def params(self) -> dict[str, Any]:
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> "World":
        """Build the world from a mapping, rejecting unknown keys and wrong types."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        defaults = cls()
        kwargs = {}
        for key, value in params.items():
            if key not in fields:
                raise KeyError(f"unknown parameter {key!r} for world {cls.name!r} "
                               f"(known: {', '.join(sorted(fields))})")
            kwargs[key] = _coerce(key, value, getattr(defaults, key), cls.name)
        world = cls(**kwargs)
        world.validate()
        return world

    def validate(self) -> None:
        """Raise ValueError naming the parameter if the combination is impossible."""

    # == what the evaluator, the leaderboard and the figures ask of a world ====================
    #: the score a leaderboard table of this world is ranked by (higher is better), its range
    headline: ClassVar[str] = "ari"
    headline_range: ClassVar[tuple[float, float]] = (-1.0, 1.0)
    #: the headline's column title, and the world's further columns of a leaderboard table:
    #: (title, metric); ``"min:NAME"`` shows the lowest seed's value of metric NAME
    headline_title: ClassVar[str] = "ARI"
    table_metrics: ClassVar[tuple[tuple[str, str], ...]] = (("ARI min", "min:ari"), ("AMI", "ami"))
    #: the metrics every successful record of this world carries
    required_metrics: ClassVar[tuple[str, ...]] = ("ari", "ami", "nll_nats", "bits_gained")
    #: what a method's labels (or map) are called in a record's ``predictor`` field
    implied_by: ClassVar[str] = "the labels"
    #: what :meth:`split_size` counts, for tables of datasets
    size_unit: ClassVar[str] = "episodes"
    #: parameters of the tiny version of this world's datasets (``reproduce --quick``, CI)
    quick_overrides: ClassVar[dict[str, Any]] = {}
    #: the colour-bar label of a fitted method's transition matrix in figures
    transition_label: ClassVar[str] = "$T_{pq}$ (log scale)"
    #: a world of imported recordings (no simulator): its datasets have their own leaderboard
    #: section, outside the headline, the certification and the summary
    recorded: ClassVar[bool] = False

    def not_applicable(self) -> dict[str, str]:
        """Reference rows this world cannot compute, each with the reason (default: none); the
        evaluator refuses them with the reason and the leaderboard lists them as such."""
        return {}

    def prediction_metrics(self, queries, log_lik: np.ndarray, marginal_log_lik: np.ndarray
                           ) -> dict[str, Any]:
        """Prediction metrics beyond the pooled ones, from each query's log-likelihood (nats)
        under the method's predictor and under the marginal (default: none)."""
        return {}

    @property
    def map_shape(self) -> tuple[int, int] | None:
        """Shape of the visual-field map a method must return, or None if it returns none."""
        return None

    @property
    def pixel_map_shape(self) -> tuple[int, int] | None:
        """Shape of the pixel map a method must return (retina, hidden body), or None."""
        return None

    def scored_steps(self, test_truth: Mapping[str, np.ndarray]) -> ScoredSteps:
        """Default: every test step, against :attr:`truth_label` (none without one)."""
        if not self.truth_label:
            return ScoredSteps(None, None, 0)
        labels = np.asarray(test_truth[self.truth_label])
        return ScoredSteps(np.ones(len(labels), bool), labels, 0)

    def evaluator_view(self, train, test, setup_truth: Mapping[str, np.ndarray]):
        """The observations as the evaluator's predictors read them (default: as given).

        A world whose agent reads its sensor in a hidden order (retina ``permute_fields``)
        restores the simulator's order here, so outcomes are scored in the world's own terms.
        """
        return train, test

    def implied_log_proba(self, train, test, outputs: Mapping[str, np.ndarray], queries,
                          answers: np.ndarray, alpha: float | str,
                          info: dict | None = None) -> np.ndarray:  # pragma: no cover - abstract
        """log P(true outcome) per query under the predictor a method's outputs imply.

        Outcome statistics pooled per contingency on ``train`` (see :mod:`smcbench.predictor`);
        ``alpha`` is a smoothing strength or ``"heldout"``, the value used goes to
        ``info["alpha"]``.  The *marginal predictor* is this with :meth:`structure_free_outputs`.
        """
        raise NotImplementedError(f"world {self.name!r} implies no predictor")

    def structure_free_outputs(self, n_train: int, n_test: int) -> dict[str, np.ndarray]:
        """Outputs that say nothing: one contingency (the ``@marginal`` row, the marginal)."""
        out = {"labels_train": np.zeros(n_train, np.int64), "labels_test": np.zeros(n_test, np.int64)}
        if self.map_shape is not None:
            out["visual_field_map"] = np.full(self.map_shape, -1, np.int64)
        return out

    def truth_outputs(self, train_truth: Mapping[str, np.ndarray],
                      test_truth: Mapping[str, np.ndarray], n_train: int,
                      n_test: int) -> dict[str, np.ndarray]:
        """The hidden truth in a method's output format (the ``@truth`` row)."""
        if not self.truth_label:
            return self.structure_free_outputs(n_train, n_test)
        return {"labels_train": np.asarray(train_truth[self.truth_label], np.int64),
                "labels_test": np.asarray(test_truth[self.truth_label], np.int64)}

    def chance_outputs(self, rng: np.random.Generator, n_train: int,
                       n_test: int) -> dict[str, np.ndarray]:
        """Uniformly random outputs of the known number of contingencies (the ``@chance`` row)."""
        k = self.n_contingencies
        out = {"labels_train": rng.integers(0, k, n_train), "labels_test": rng.integers(0, k, n_test)}
        if self.map_shape is not None:
            out["visual_field_map"] = rng.integers(-1, self.map_shape[1], self.map_shape)
        return out

    def state_majority_outputs(self, train, test, train_truth: Mapping[str, np.ndarray],
                               seed: int) -> dict[str, np.ndarray]:  # pragma: no cover - abstract
        """The ``@state-majority`` row: the baselines' discretisation labelled by majority vote
        with the truth (each state takes the majority truth label of its train steps).  It is
        not a bound: a method may beat it by using what one state cannot show (time, context)."""
        raise NotImplementedError(f"world {self.name!r} has no @state-majority row")

    def recovery_metrics(self, truth: np.ndarray, labels: np.ndarray) -> dict[str, Any]:
        """Metrics of contingency recovery beyond ARI/AMI on the scored steps (their truth and a
        method's labels), for example a class-balanced score (default: none)."""
        return {}

    def single_reading_bound(self, setup_truth: Mapping[str, np.ndarray], obs,
                             truth: Mapping[str, np.ndarray]) -> np.ndarray | None:
        """The ``@bound-single-reading`` labels of one split: each step's Bayes-optimal label
        from its own reading (sensor and motor) alone, which no method labelling steps one
        reading at a time can beat; None for a world without per-step truth.

        Default: the majority truth label of the split's steps with the same reading (exact
        identity; steps labelled -1 do not vote), Bayes-optimal on that sample.  With
        continuous readings every reading is its own group and this is the truth itself, a
        bound but not a tight one: such a world overrides this with its posterior.
        """
        if not self.truth_label:
            return None
        label = np.asarray(truth[self.truth_label], np.int64)
        rows = np.column_stack([np.asarray(obs.sensor, np.float64).reshape(len(label), -1),
                                np.asarray(obs.motor, np.float64).reshape(len(label), -1)])
        key = np.ascontiguousarray(rows).view(np.dtype((np.void, 8 * rows.shape[1]))).ravel()
        group = np.unique(key, return_inverse=True)[1].ravel()
        ok = label >= 0
        k = int(label.max(initial=0)) + 1
        votes = np.bincount(group[ok] * k + label[ok],
                            minlength=(int(group.max(initial=0)) + 1) * k).reshape(-1, k)
        return votes.argmax(axis=1)[group].astype(np.int64)

    def extra_metrics(self, train, test, queries, outputs: Mapping[str, np.ndarray]
                      ) -> dict[str, Any]:
        """Metrics of this world beyond ARI/AMI and prediction (default: none)."""
        return {}


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _coerce(key: str, value: Any, default: Any, world: str) -> Any:
    """Coerce a spec or command-line value to the type of the parameter's default."""
    kind = type(default)
    try:
        if isinstance(default, bool):
            if isinstance(value, str):
                if value.lower() in ("true", "1", "yes"):
                    return True
                if value.lower() in ("false", "0", "no"):
                    return False
                raise ValueError
            if isinstance(value, bool):
                return value
            raise ValueError
        if isinstance(default, int):
            if isinstance(value, bool):
                raise ValueError
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if isinstance(default, float):
            if isinstance(value, bool):
                raise ValueError
            return float(value)
        if isinstance(default, tuple):
            if isinstance(value, str):
                value = [v for v in value.replace("[", "").replace("]", "").split(",") if v.strip()]
            inner = type(default[0]) if default else float
            return tuple(inner(v) for v in value)
        if isinstance(default, str):
            if not isinstance(value, str):
                raise ValueError
            return value
    except (TypeError, ValueError):
        pass
    else:
        return value
    raise TypeError(f"parameter {key!r} of world {world!r} expects {kind.__name__}, got {value!r}")


def majority_outputs(train_states: np.ndarray, test_states: np.ndarray, train_label: np.ndarray,
                     n_states: int) -> dict[str, np.ndarray]:
    """Each discrete state takes the majority truth label of its train steps (ties: the lowest
    label); a step in no state (-1), or a state never seen in train, gets label 0."""
    ok = (train_states >= 0) & (train_label >= 0)
    k = int(train_label.max()) + 1
    votes = np.bincount(train_states[ok] * k + train_label[ok],
                        minlength=n_states * k).reshape(n_states, k)
    best = votes.argmax(axis=1)
    return {name: np.where(s >= 0, best[np.maximum(s, 0)], 0).astype(np.int64)
            for name, s in (("labels_train", train_states), ("labels_test", test_states))}
