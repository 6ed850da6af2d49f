"""What a method receives: observations and prediction queries, as read-only arrays.

Neither class holds truth, a path, or a reference to a dataset: a method gets plain numpy arrays
and a description of its own body (motor and sensor shapes, the command set).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)  # own the memory: nothing outside can change it
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Observations:
    """The sensorimotor experience of one split: one row per step.

    ``t`` is the step's index within its episode, ``episode`` the episode id, ``motor`` the motor
    state, ``command`` the motor displacement that led to the step (zero at an episode's first
    step) and ``sensor`` the sensory reading.  ``description`` tells the world's name, the motor
    and sensor names and ranges and, for discrete worlds, the command set.
    """

    t: np.ndarray
    episode: np.ndarray
    motor: np.ndarray
    command: np.ndarray
    sensor: np.ndarray
    description: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("t", "episode", "motor", "command", "sensor"):
            arr = _frozen(getattr(self, name))
            if len(arr) != n:
                raise ValueError(f"Observations.{name} has {len(arr)} rows, expected {n}")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "description", copy.deepcopy(dict(self.description)))

    @classmethod
    def adopt(cls, columns: dict[str, np.ndarray], description: dict[str, Any]) -> "Observations":
        """Wrap freshly decoded arrays without copying them (the loader hands over ownership).

        The arrays are made read-only in place, so a 1e7-step split costs its arrays once.
        """
        n = len(columns["t"])
        obj = object.__new__(cls)
        for name in ("t", "episode", "motor", "command", "sensor"):
            arr = np.asarray(columns[name])
            if len(arr) != n:
                raise ValueError(f"Observations.{name} has {len(arr)} rows, expected {n}")
            arr.setflags(write=False)
            object.__setattr__(obj, name, arr)
        object.__setattr__(obj, "description", copy.deepcopy(dict(description)))
        return obj

    def __len__(self) -> int:
        return len(self.t)

    @property
    def n_steps(self) -> int:
        return len(self.t)

    def transitions(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices (i, j) of consecutive steps of the same episode: j = i + 1."""
        i = np.nonzero(self.episode[1:] == self.episode[:-1])[0]
        return i, i + 1

    def batches(self, size: int = 1 << 16) -> Iterator["Observations"]:
        """Iterate over consecutive row blocks (for methods that learn online)."""
        for start in range(0, len(self), size):
            sl = slice(start, start + size)
            yield Observations(self.t[sl], self.episode[sl], self.motor[sl], self.command[sl],
                               self.sensor[sl], self.description)

    def to_pandas(self):
        """A DataFrame with one column per scalar, named as the description names the body's
        motors and sensors (``theta``, ``distance``; a command is ``d_`` + its motor's name),
        else ``motor_0``, ``sensor_3``, ..."""
        import pandas as pd

        motors = self.description.get("motor_names") or []
        sensors = self.description.get("sensor_names") or []
        cols: dict[str, np.ndarray] = {"t": self.t, "episode": self.episode}
        for name, names in (("motor", motors), ("command", [f"d_{m}" for m in motors]),
                            ("sensor", sensors)):
            arr = getattr(self, name).reshape(len(self), -1)
            named = len(names) == arr.shape[1] and len(set(names)) == len(names) \
                and not set(names) & set(cols)
            for k in range(arr.shape[1]):
                cols[str(names[k]) if named else f"{name}_{k}"] = arr[:, k]
        return pd.DataFrame(cols)


@dataclass(frozen=True, eq=False)
class Queries:
    """Counterfactual prediction queries on the test split.

    Query ``i`` asks about test step ``step[i]``: what will the outcome be after the motor
    action ``target[i]`` (world specific; see ``description["query"]``)?  The answer is one of
    ``n_outcomes`` symbols; ``alphabet`` describes them (sensor bin edges, known patches, or a
    codebook).  A method answers with an ``(n_queries, n_outcomes)`` array of log-probabilities.
    """

    step: np.ndarray
    target: np.ndarray
    n_outcomes: int
    alphabet: dict[str, np.ndarray] = field(default_factory=dict)
    description: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "step", _frozen(self.step))
        object.__setattr__(self, "target", _frozen(self.target))
        object.__setattr__(self, "alphabet", {k: _frozen(v) for k, v in self.alphabet.items()})
        object.__setattr__(self, "description", copy.deepcopy(dict(self.description)))
        if len(self.target) != len(self.step):
            raise ValueError("Queries.target and Queries.step differ in length")

    def __len__(self) -> int:
        return len(self.step)

    def to_pandas(self):
        import pandas as pd

        cols: dict[str, np.ndarray] = {"step": self.step}
        tgt = self.target.reshape(len(self), -1)
        for k in range(tgt.shape[1]):
            cols[f"target_{k}"] = tgt[:, k]
        return pd.DataFrame(cols)


@dataclass(frozen=True, eq=False)
class Truth:
    """Hidden labels of one split: per step, per episode, static, and the instance's setup
    (for example a naive agent's pixel order); never given to methods."""

    steps: dict[str, np.ndarray]
    episodes: dict[str, np.ndarray] = field(default_factory=dict)
    static: dict[str, np.ndarray] = field(default_factory=dict)
    setup: dict[str, np.ndarray] = field(default_factory=dict)

    def to_pandas(self):
        """Per-step labels as a DataFrame (multi-column labels are split into ``name_k``)."""
        import pandas as pd

        cols = {}
        for name, arr in self.steps.items():
            if arr.ndim == 1:
                cols[name] = arr
            else:
                flat = arr.reshape(len(arr), -1)
                for k in range(flat.shape[1]):
                    cols[f"{name}_{k}"] = flat[:, k]
        return pd.DataFrame(cols)
