"""The import map: which message fields are the body's motor state, command and sensor, and how
the log becomes episodes and splits.  One JSON object (see the README's "Your own robot"):

``name``, ``version``, ``description``
    the dataset's name (letters, digits, ``-``, ``_``), version (default ``"1"``) and text;
``clock``
    ``{"rate_hz": R}`` (a step every 1/R s) or ``{"topic": "/t"}`` (a step at each message of
    ``/t``); each field takes its topic's latest message at a step (zero-order hold);
``motor``, ``command``, ``sensor``
    lists of message paths (:mod:`smcbench.ros.paths`), each a string or
    ``{"path": ..., "clip": [lo, hi]}`` (values clipped; ``nan`` and ``+inf`` become ``hi``,
    ``-inf`` becomes ``lo``); ``motor`` may be empty, ``command`` and ``sensor`` may not;
``time``
    ``"header"`` (default) or ``"log"``: which time a message is at.  With ``"header"`` a topic
    whose messages carry a ``std_msgs/Header`` (a field ``header``) is at its ``header.stamp``
    (the time of the measurement, as ROS tools align messages), any other topic at its log time
    (when the recorder received it); with ``"log"`` every topic is at its log time;
``episodes``
    ``{"gap_s": G, "topic": "/path", "min_steps": M}``: a step where some mapped topic's
    latest message is older than G seconds is dropped and ends its episode; with ``topic``, an
    episode also ends where that field's value changes; episodes shorter than M are dropped;
``split``
    ``{"test_fraction": F}``: the last episodes in time, about F of the steps, are the test
    split (whole episodes, after every train episode);
``truth`` (optional)
    ``{"name": "wall", "paths": [...], "bins": [[edges], ...] | null}``: hidden per-step
    labels, each distinct value (or cell of the bins) one label; never given to a method;
``n_contingencies``
    the known-k track's k (default: the number of truth labels; required without truth);
``prediction`` (optional)
    ``{"outcome_bins": 16, "context_bins": 10, "horizons": [1, 10], "window": 50}``.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .paths import MessagePath, PathError, parse_path

FIELDS = ("name", "version", "description", "clock", "time", "motor", "command", "sensor", "episodes",
          "split", "truth", "n_contingencies", "prediction")
#: the message times a map can choose (the first is the default)
TIMES = ("header", "log")
PREDICTION_DEFAULTS = {"outcome_bins": 16, "context_bins": 10, "horizons": [1, 10], "window": 50}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


class MapError(ValueError):
    """A map that is malformed or does not fit the log; names the map field (and topic)."""


@dataclass(frozen=True)
class FieldMap:
    """One mapped field: its message path and optional clip range."""

    path: MessagePath
    clip: tuple[float, float] | None = None


@dataclass(frozen=True)
class ImportMap:
    """A parsed, checked map (see the module)."""

    name: str
    version: str
    description: str
    rate_hz: float | None
    clock_topic: str | None
    motor: tuple[FieldMap, ...]
    command: tuple[FieldMap, ...]
    sensor: tuple[FieldMap, ...]
    gap_s: float | None
    episode_path: MessagePath | None
    min_steps: int
    test_fraction: float
    truth_name: str = ""
    truth: tuple[FieldMap, ...] = ()
    truth_bins: tuple[tuple[float, ...] | None, ...] = ()
    n_contingencies: int | None = None
    prediction: dict[str, Any] = field(default_factory=lambda: dict(PREDICTION_DEFAULTS))
    sha256: str = ""
    #: ``"header"``: a topic with a std_msgs/Header is at its stamp; ``"log"``: log times
    time: str = TIMES[0]

    @property
    def observed(self) -> tuple[FieldMap, ...]:
        return self.motor + self.command + self.sensor

    def topics(self) -> set[str]:
        """Every topic the map reads (observations, truth, clock, episode field)."""
        out = {f.path.topic for f in self.observed + self.truth}
        if self.clock_topic:
            out.add(self.clock_topic)
        if self.episode_path is not None:
            out.add(self.episode_path.topic)
        return out


def _fail(where: str, msg: str):
    raise MapError(f"map field {where!r}: {msg}")


def _number(value: Any, where: str, low: float = -math.inf, strict_low: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(where, f"expected a number, got {value!r:.60}")
    if value < low or (strict_low and value == low):
        _fail(where, f"must be {'>' if strict_low else '>='} {low:g}, got {value!r}")
    return float(value)


def _int(value: Any, where: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        _fail(where, f"expected a whole number >= {low}, got {value!r:.60}")
    return int(value)


def _object(raw: Any, where: str, known: tuple[str, ...]) -> dict:
    if not isinstance(raw, dict):
        _fail(where, f"expected an object, got {type(raw).__name__}")
    unknown = sorted(set(raw) - set(known))
    if unknown:
        _fail(where, f"unknown key {unknown[0]!r} (known: {', '.join(known)})")
    return raw


def _path(text: Any, where: str) -> MessagePath:
    try:
        return parse_path(text)
    except PathError as exc:
        _fail(where, str(exc))


def _fields(raw: Any, where: str, required: bool) -> tuple[FieldMap, ...]:
    if raw is None and not required:
        return ()
    if not isinstance(raw, list) or (required and not raw):
        _fail(where, "expected a non-empty list of message paths" if required
              else "expected a list of message paths")
    out = []
    for k, item in enumerate(raw):
        at = f"{where}[{k}]"
        if isinstance(item, dict):
            _object(item, at, ("path", "clip"))
            if "path" not in item:
                _fail(at, "lacks 'path'")
            clip = item.get("clip")
            if clip is not None:
                if not isinstance(clip, list) or len(clip) != 2:
                    _fail(f"{at}.clip", "expected [lo, hi]")
                lo, hi = (_number(v, f"{at}.clip") for v in clip)
                if not lo < hi:
                    _fail(f"{at}.clip", f"expected lo < hi, got {clip}")
                clip = (lo, hi)
            out.append(FieldMap(_path(item["path"], f"{at}.path"), clip))
        else:
            out.append(FieldMap(_path(item, at)))
    return tuple(out)


def parse_map(raw: Any, sha256: str = "") -> ImportMap:
    """Check a map's JSON value; every error is one line naming the map field."""
    raw = _object(raw, "map", FIELDS)
    for key in ("name", "clock", "command", "sensor", "episodes", "split"):
        if key not in raw:
            _fail(key, "missing (the map must say it)")
    name = raw["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        _fail("name", f"expected letters, digits, '-' and '_' (at most 64), got {name!r:.60}")
    version = raw.get("version", "1")
    if not isinstance(version, str) or not version:
        _fail("version", f"expected a non-empty string, got {version!r:.40}")
    description = raw.get("description", "")
    if not isinstance(description, str):
        _fail("description", "expected a string")
    clock = _object(raw["clock"], "clock", ("rate_hz", "topic"))
    if ("rate_hz" in clock) == ("topic" in clock):
        _fail("clock", "give exactly one of 'rate_hz' (a fixed step rate) or 'topic' (a step "
                       "at each of its messages)")
    rate = _number(clock["rate_hz"], "clock.rate_hz", 0.0, strict_low=True) if "rate_hz" in clock else None
    clock_topic = None
    if "topic" in clock:
        if not isinstance(clock["topic"], str) or not clock["topic"].startswith("/"):
            _fail("clock.topic", f"expected a topic name like /scan, got {clock['topic']!r:.60}")
        clock_topic = clock["topic"]
    time = raw.get("time", TIMES[0])
    if time not in TIMES:
        _fail("time", f"expected one of {', '.join(repr(t) for t in TIMES)}, got {time!r:.40}")
    episodes = _object(raw["episodes"], "episodes", ("gap_s", "topic", "min_steps"))
    if "gap_s" not in episodes and "topic" not in episodes:
        _fail("episodes", "give 'gap_s' (a silence that ends an episode) and/or 'topic'")
    gap = _number(episodes["gap_s"], "episodes.gap_s", 0.0, strict_low=True) \
        if "gap_s" in episodes else None
    episode_path = _path(episodes["topic"], "episodes.topic") if "topic" in episodes else None
    min_steps = _int(episodes.get("min_steps", 2), "episodes.min_steps", 2)
    split = _object(raw["split"], "split", ("test_fraction",))
    if "test_fraction" not in split:
        _fail("split", "lacks 'test_fraction'")
    fraction = _number(split["test_fraction"], "split.test_fraction", 0.0, strict_low=True)
    if fraction >= 1:
        _fail("split.test_fraction", f"must be below 1, got {fraction}")
    truth_name, truth, bins = "", (), ()
    if raw.get("truth") is not None:
        t = _object(raw["truth"], "truth", ("name", "paths", "bins"))
        truth_name = t.get("name", "truth")
        if not isinstance(truth_name, str) or not _NAME.match(truth_name):
            _fail("truth.name", f"expected a short name like 'wall', got {truth_name!r:.40}")
        truth = _fields(t.get("paths"), "truth.paths", required=True)
        raw_bins = t.get("bins")
        if raw_bins is None:
            bins = (None,) * len(truth)
        else:
            if not isinstance(raw_bins, list) or len(raw_bins) != len(truth):
                _fail("truth.bins", f"expected one list of edges (or null) per path "
                                    f"({len(truth)})")
            out = []
            for k, edges in enumerate(raw_bins):
                if edges is None:
                    out.append(None)
                    continue
                if not isinstance(edges, list) or not edges:
                    _fail(f"truth.bins[{k}]", "expected a non-empty list of edges or null")
                values = tuple(_number(v, f"truth.bins[{k}]") for v in edges)
                if any(b <= a for a, b in zip(values, values[1:])):
                    _fail(f"truth.bins[{k}]", "edges must increase")
                out.append(values)
            bins = tuple(out)
    k = raw.get("n_contingencies")
    k = None if k is None else _int(k, "n_contingencies", 1)
    if k is None and not truth:
        _fail("n_contingencies", "required when no truth is mapped (the known-k track's k)")
    pred = dict(PREDICTION_DEFAULTS)
    pred.update(_object(raw.get("prediction", {}), "prediction", tuple(PREDICTION_DEFAULTS)))
    pred["outcome_bins"] = _int(pred["outcome_bins"], "prediction.outcome_bins", 2)
    pred["context_bins"] = _int(pred["context_bins"], "prediction.context_bins", 1)
    pred["window"] = _int(pred["window"], "prediction.window", 1)
    hs = pred["horizons"]
    if not isinstance(hs, list) or not hs:
        _fail("prediction.horizons", "expected a non-empty list of step counts")
    pred["horizons"] = sorted({_int(h, "prediction.horizons", 1) for h in hs})
    return ImportMap(name=name, version=version, description=description, rate_hz=rate,
                     clock_topic=clock_topic,
                     motor=_fields(raw.get("motor", []), "motor", required=False),
                     command=_fields(raw["command"], "command", required=True),
                     sensor=_fields(raw["sensor"], "sensor", required=True),
                     gap_s=gap, episode_path=episode_path, min_steps=min_steps,
                     test_fraction=fraction, truth_name=truth_name, truth=truth,
                     truth_bins=bins, n_contingencies=k, prediction=pred, sha256=sha256,
                     time=time)


def read_map(path: Path) -> ImportMap:
    """Read and check a map file (its SHA-256 goes into the dataset's provenance)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MapError(f"{path}: no such map file") from None
    try:
        raw = json.loads(data)
    except ValueError as exc:
        raise MapError(f"{path}: not JSON ({exc})") from None
    try:
        return parse_map(raw, hashlib.sha256(data).hexdigest())
    except MapError as exc:
        raise MapError(f"{path}: {exc}") from None
