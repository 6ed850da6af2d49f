"""The shared World protocol: what every simulated world provides to the dataset generator.

A world is a frozen dataclass of explicit parameters.  Generating a dataset instance is three
seeded steps, each a pure function of its inputs:

1. ``setup(rng)`` draws what is fixed for the whole instance and shared by its splits (for
   example the objects' textures);
2. ``rollout(setup, split, rng)`` simulates all episodes of one split, vectorised;
   ``rollout_batches`` yields the same split as consecutive blocks of whole episodes, so a
   long split streams to disk in bounded memory (its concatenation is ``rollout``);
3. ``queries(setup, train, test, rng)`` draws counterfactual prediction queries on the test
   split and answers them with the simulator (inputs are observable, answers are truth).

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
    """

    inputs: dict[str, np.ndarray]
    answers: dict[str, np.ndarray]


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
        raise NotImplementedError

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
