"""From messages at their own times to steps on one clock: zero-order hold, episodes, splits.

Every mapped field is a *series*: its topic's message times (ns) and one row of values per
message.  The step clock ticks at a fixed rate or at each message of a clock topic, from the
moment every mapped topic has spoken to the moment the first of them falls silent for good.
At each tick a field takes its topic's latest message (zero-order hold).  A tick where some
topic's latest message is older than the map's gap is dropped, and ends its episode; so does a
change of the episode field.  Episodes are numbered in time order; the test split is the last
whole episodes, so no train step comes after a test step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NS = 1_000_000_000


class TimelineError(ValueError):
    """A log whose times cannot make steps (a clock going backwards, no overlap); names the topic."""


@dataclass(frozen=True)
class Series:
    """One mapped field: ``times`` (ns, log order) and ``values`` (n_messages, width)."""

    topic: str
    field: str
    times: np.ndarray
    values: np.ndarray


def check_clock(topic: str, times: np.ndarray, source: str = "log time") -> None:
    """Refuse a topic whose times (``source``: its log time or a header field) go backwards in
    log order (one line naming the topic, the field and where)."""
    back = np.nonzero(np.diff(times) < 0)[0]
    if len(back):
        i = int(back[0]) + 1
        raise TimelineError(f"topic {topic}: the clock goes backwards at message {i} "
                            f"({seconds(times[i])} s after {seconds(times[i - 1])} s, {source})")


def seconds(t_ns: int | np.integer) -> str:
    """A time in ns as exact decimal seconds (a float would print 1 ns apart as equal)."""
    t = int(t_ns)
    return f"{'-' if t < 0 else ''}{abs(t) // NS}.{abs(t) % NS:09d}"


def ticks(times: dict[str, np.ndarray], rate_hz: float | None,
          clock_topic: str | None) -> np.ndarray:
    """The step clock (ns): every ``1 / rate_hz`` or each message of ``clock_topic``, over the
    span where every topic of ``times`` has a message at or before the tick."""
    empty = sorted(t for t, v in times.items() if len(v) == 0)
    if empty:
        raise TimelineError(f"topic {empty[0]}: no messages in the log")
    start = max(int(v[0]) for v in times.values())
    end = min(int(v[-1]) for v in times.values()) if clock_topic is None else \
        max(int(v[-1]) for v in times.values())
    if rate_hz is not None:
        period = int(round(NS / rate_hz))
        if period <= 0:
            raise TimelineError(f"clock rate {rate_hz} Hz is finer than a nanosecond")
        if end < start:
            raise TimelineError("the mapped topics never all have a message at once "
                                "(no step can be made)")
        return start + period * np.arange((end - start) // period + 1, dtype=np.int64)
    clock = times[clock_topic]
    return clock[clock >= start]


def hold(series_times: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index of the latest message at or before each tick, its age in ns)."""
    idx = np.searchsorted(series_times, at, side="right") - 1
    assert (idx >= 0).all()
    return idx, at - series_times[idx]


def episodes(at: np.ndarray, held: list[np.ndarray], ages: list[np.ndarray],
             gap_ns: int | None, marker: np.ndarray | None, min_steps: int,
             clocked: bool) -> np.ndarray:
    """Episode id of each tick (-1: dropped), numbered from 0 in time order.

    A tick is kept where every age is at most ``gap_ns``; a run of kept ticks is one episode,
    cut where ``marker`` (the held episode field) changes or, for a clock topic, where two
    ticks are more than ``gap_ns`` apart.  A run ends at its last tick that brought a new
    message of some topic (``held``: each topic's message index per tick), so that a silence
    does not end an episode with steps that only repeat its last readings.  Runs shorter than
    ``min_steps`` are dropped.
    """
    n = len(at)
    ok = np.ones(n, bool)
    if gap_ns is not None:
        for age in ages:
            ok &= age <= gap_ns
    new = np.ones(n, bool)
    fresh = np.ones(n, bool)
    if n:
        new[1:] = ~ok[:-1]
        if marker is not None:
            new[1:] |= np.any(marker[1:] != marker[:-1], axis=1)
        if clocked and gap_ns is not None:
            new[1:] |= np.diff(at) > gap_ns
        fresh[1:] = np.any([h[1:] != h[:-1] for h in held], axis=0) if held else True
    run = np.cumsum(new) - 1
    n_runs = int(run.max(initial=-1)) + 1
    last_fresh = np.full(n_runs, -1, np.int64)
    np.maximum.at(last_fresh, run, np.where(fresh | new, np.arange(n), -1))
    ok &= np.arange(n) <= last_fresh[run]
    length = np.bincount(run[ok], minlength=n_runs)
    ok &= length[run] >= min_steps
    kept_runs = np.unique(run[ok])
    out = np.full(n, -1, np.int64)
    out[ok] = np.searchsorted(kept_runs, run[ok])
    return out


def test_start(episode: np.ndarray, fraction: float) -> int:
    """The first test episode: the episode boundary nearest to ``1 - fraction`` of the steps,
    with at least one episode on each side."""
    counts = np.bincount(episode)
    if len(counts) < 2:
        raise TimelineError(f"the log makes {len(counts)} episode(s); a train and a test split "
                            f"need at least 2 (shorten episodes.gap_s or episodes.min_steps?)")
    before = np.cumsum(counts)[:-1]                    # steps before episode e + 1
    best = int(np.argmin(np.abs(before - (1.0 - fraction) * counts.sum())))
    return best + 1
