"""``smcbench import``: a recorded ROS log and a map become a standard dataset instance.

The log's mapped topics are read raw (:mod:`smcbench.ros.source`), their fields decoded for all
messages at once (:mod:`smcbench.ros.cdr`), resampled onto the step clock and cut into episodes
and splits (:mod:`smcbench.ros.timeline`); the test split's held-out transitions become the
queries (:meth:`smcbench.worlds.recorded.Recorded.held_out`).  The instance is written like a
generated one (train and test MCAP, manifest with content hashes), so ``smcbench verify``,
``smcbench evaluate --dataset DIR`` and every method work on it; truth is on its own channels.
The same log and map give the same bytes.
"""
from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..files import atomic_write
from ..logs import file_sha256
from ..spec import EVALUATION_DEFAULTS, DatasetSpec
from ..storage import write_instance
from ..worlds.base import OBS_COLUMNS, Rollout
from ..worlds.recorded import CODEBOOK, Recorded
from .cdr import Decoder, DecodeError, Node
from .mapfile import FieldMap, ImportMap, MapError, read_map
from .msgdef import MsgDefError, normal_type, parse_definitions
from .outfolder import check_out, staged
from .paths import MessagePath, PathError, add_request, parse_path
from .source import TopicData, read_topics
from .timeline import NS, Series, TimelineError, check_clock, episodes, hold, test_start, ticks

logger = logging.getLogger(__name__)

#: the instance seed of an imported dataset (a recorded log has one instance)
SEED = 0
#: train rows the sensor codebook's k-means is fitted on (evenly spaced)
CODEBOOK_ROWS = 20000
#: the folder, inside the instance, of the spec file the leaderboard reads
SPEC_FOLDER = "spec"


def decode_series(data: dict[str, TopicData], paths: list[MessagePath]) -> list[Series]:
    """Every path's values for all messages of its topic, in one decoding pass per topic."""
    out: list[Series | None] = [None] * len(paths)
    by_topic: dict[str, list[int]] = {}
    for k, p in enumerate(paths):
        by_topic.setdefault(p.topic, []).append(k)
    for topic, ks in sorted(by_topic.items()):
        td = data[topic]
        try:
            defs = parse_definitions(td.type, td.definition)
        except MsgDefError as exc:
            raise MapError(f"topic {topic}: {exc}") from None
        top = normal_type(td.type, td.type.split("/")[0])
        root = Node()
        for j, k in enumerate(ks):
            try:
                add_request(root, paths[k], j, defs, top)
            except PathError as exc:
                raise MapError(str(exc)) from None
        values = Decoder(defs, top, td.payloads, td.flavor, topic).decode(root, len(ks))
        for j, k in enumerate(ks):
            out[k] = Series(topic, paths[k].fields, td.times, values[j])
    return out  # type: ignore[return-value]


#: a topic timed by its header stamps whose stamps sit further than this from its log times
#: (median) cannot be mixed with topics timed by their log times: another clock
MIXED_CLOCKS_S = 1.0


def has_header(td: TopicData) -> bool:
    """Whether the topic's messages carry a ``std_msgs/Header`` as their field ``header``."""
    try:
        defs = parse_definitions(td.type, td.definition)
    except MsgDefError as exc:
        raise MapError(f"topic {td.topic}: {exc}") from None
    top = normal_type(td.type, td.type.split("/")[0])
    return any(f.name == "header" and f.array is None and f.type == "std_msgs/Header"
               for f in defs.get(top, []))


def message_times(m: ImportMap, data: dict[str, TopicData]) -> dict[str, TopicData]:
    """Each topic at the times the map says (``time``): its header stamps (``"header"``, for a
    topic whose messages carry one) or its log times; every clock checked in log order.

    A stamp of 0 (unset by the publisher) and a mix of header-stamped topics on another clock
    than the log-timed ones (simulation time against wall time) are one-line errors naming the
    topic and the field."""
    stamped = sorted(t for t in data if m.time == "header" and has_header(data[t]))
    out = dict(data)
    offsets = {}
    if stamped:
        paths = [parse_path(f"{t}.header.stamp.{f}") for t in stamped for f in ("sec", "nanosec")]
        values = decode_series(data, paths)
        for j, topic in enumerate(stamped):
            sec, nsec = values[2 * j].values[:, 0], values[2 * j + 1].values[:, 0]
            stamp = sec.astype(np.int64) * NS + nsec.astype(np.int64)
            unset = np.nonzero(stamp == 0)[0]
            if len(unset):
                raise TimelineError(f"topic {topic}: field header.stamp is 0 (unset) in message "
                                    f"{int(unset[0])}; map \"time\": \"log\" to use the log times")
            log = data[topic].times
            out[topic] = replace(data[topic], times=stamp)
            if len(stamp):
                offsets[topic] = float(np.median(stamp - log)) / NS
    for topic in sorted(out):
        check_clock(topic, out[topic].times, "field header.stamp" if topic in offsets
                    else "log time")
    plain = sorted(set(data) - set(stamped))
    far = sorted((t for t, off in offsets.items() if abs(off) > MIXED_CLOCKS_S))
    if far and plain:
        raise TimelineError(f"topic {far[0]}: field header.stamp is {offsets[far[0]]:+.3f} s from "
                            f"its log times (another clock, e.g. simulation time) while topic "
                            f"{plain[0]} has no header and is at its log time; map \"time\": "
                            f"\"log\" to use the log times of every topic")
    return out


def _finite(series: Series, fm: FieldMap) -> np.ndarray:
    """A field's values with its clip applied; non-finite values without a clip are an error."""
    v = series.values
    if fm.clip is not None:
        lo, hi = fm.clip
        v = np.where(np.isnan(v), hi, v)
        return np.clip(v, lo, hi)
    bad = np.argwhere(~np.isfinite(v))
    if len(bad):
        i, j = (int(x) for x in bad[0])
        raise MapError(f"topic {series.topic}: field {series.field} is {v[i, j]} in message {i} "
                       f"(column {j}); give it a clip: {{\"path\": ..., \"clip\": [lo, hi]}}")
    return v


def _truth_labels(values: list[np.ndarray], bins) -> np.ndarray:
    """One label per step: each distinct (binned) value combination, numbered in sorted order."""
    cols = []
    for v, edges in zip(values, bins):
        cols.append(v if edges is None else np.searchsorted(np.asarray(edges), v, side="right"))
    rows = np.hstack([np.asarray(c, np.float64).reshape(len(c), -1) for c in cols])
    return np.unique(rows, axis=0, return_inverse=True)[1].ravel().astype(np.int64)


def sensor_codebook(sensor: np.ndarray, k: int) -> np.ndarray:
    """``k`` codewords of the train readings: quantile midpoints of a scalar sensor, else
    k-means (seed 0, one thread) on evenly spaced train rows."""
    x = np.asarray(sensor, np.float64).reshape(len(sensor), -1)
    if x.shape[1] == 1:
        return np.quantile(x[:, 0], (np.arange(k) + 0.5) / k)[:, None]
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits
    rows = x[np.linspace(0, len(x) - 1, min(len(x), CODEBOOK_ROWS)).astype(np.int64)]
    n = min(k, len(np.unique(rows, axis=0)))
    with threadpool_limits(1):
        centres = KMeans(n, random_state=0, n_init=1).fit(rows).cluster_centers_
    if n < k:                          # fewer distinct readings than codewords: repeat the last
        centres = np.vstack([centres, np.repeat(centres[-1:], k - n, axis=0)])
    return centres


def build(m: ImportMap, data: dict[str, TopicData]) -> tuple[Rollout, Rollout, dict[str, Any]]:
    """The train and test rollouts of a log and the body's description parameters."""
    data = message_times(m, data)
    fields = list(m.observed + m.truth)
    paths = [f.path for f in fields] + ([m.episode_path] if m.episode_path else [])
    series = decode_series(data, paths)
    times = {t: data[t].times for t in sorted({f.path.topic for f in fields})}
    if m.clock_topic:
        times.setdefault(m.clock_topic, data[m.clock_topic].times)
    at = ticks(times, m.rate_hz, m.clock_topic)
    held, ages, index = [], {}, {}
    for s in series:
        idx, age = hold(s.times, at)
        held.append(idx)
        ages[s.topic], index[s.topic] = age, idx
    gap = None if m.gap_s is None else int(round(m.gap_s * NS))
    marker = series[-1].values[held[-1]] if m.episode_path else None
    ep = episodes(at, [index[t] for t in sorted(index)], [ages[t] for t in sorted(ages)], gap,
                  marker, m.min_steps, clocked=m.clock_topic is not None)
    keep = ep >= 0
    if not keep.any():
        raise TimelineError(f"no step survives: every step has a topic silent for more than "
                            f"episodes.gap_s = {m.gap_s} s, or episodes are shorter than "
                            f"episodes.min_steps = {m.min_steps}")
    ep = ep[keep]
    cols = [_finite(s, f)[h[keep]] for s, f, h in zip(series, fields, held)]
    nm, nc, ns = len(m.motor), len(m.command), len(m.sensor)

    def block(parts: list[np.ndarray]) -> np.ndarray:
        return np.hstack(parts) if parts else np.zeros((len(ep), 0))
    motor, command = block(cols[:nm]), block(cols[nm:nm + nc])
    sensor = block(cols[nm + nc:nm + nc + ns])
    first = np.r_[True, ep[1:] != ep[:-1]]
    command = np.where(first[:, None], 0.0, command)    # nothing led to an episode's first step
    start = np.maximum.accumulate(np.where(first, np.arange(len(ep)), 0))
    truth = {}
    if m.truth:
        truth[m.truth_name] = _truth_labels(cols[nm + nc + ns:nm + nc + ns + len(m.truth)],
                                            m.truth_bins)
    split = test_start(ep, m.test_fraction)
    rolls = []
    for sel, base in ((ep < split, 0), (ep >= split, split)):
        obs = {"t": (np.arange(len(ep)) - start)[sel].astype(np.int64),
               "episode": (ep[sel] - base).astype(np.int64), "motor": motor[sel],
               "command": command[sel], "sensor": sensor[sel]}
        rolls.append(Rollout(obs={c: obs[c] for c in OBS_COLUMNS},
                             truth={k: v[sel] for k, v in truth.items()}))
    train, test = rolls
    names = {"motor_names": [f.path.text for f in m.motor],
             "command_names": [f.path.text for f in m.command],
             "sensor_names": [f.path.text for f in m.sensor]}
    low = train.obs["motor"].min(axis=0) if nm else np.zeros(0)
    high = train.obs["motor"].max(axis=0) if nm else np.zeros(0)
    k = m.n_contingencies if m.n_contingencies is not None else \
        int(len(np.unique(truth[m.truth_name])))
    params = {**names, "motor_low": [float(v) for v in low], "motor_high": [float(v) for v in high],
              "contingencies": k, "truth_label": m.truth_name,
              "outcome_bins": m.prediction["outcome_bins"],
              "context_bins": m.prediction["context_bins"],
              "horizons": list(m.prediction["horizons"]), "window": m.prediction["window"]}
    return train, test, params


def import_log(log: str | Path, map_file: str | Path | ImportMap, out: str | Path) -> Path:
    """Import a recorded log into the dataset folder ``out`` (see the module); returns it.

    ``map_file`` is a map file's path or a parsed :class:`~smcbench.ros.mapfile.ImportMap`.
    Errors (the map, the log, the decoder, the clock) are one line naming the topic and field.
    """
    log, out = Path(log), Path(out)
    m = map_file if isinstance(map_file, ImportMap) else read_map(Path(map_file))
    check_out(out)
    logger.info("reading %s", log)
    data = read_topics(log, m.topics())
    try:
        train, test, params = build(m, data)
    except DecodeError as exc:
        raise MapError(str(exc)) from None
    codebook = sensor_codebook(train.obs["sensor"], params["outcome_bins"])
    log_hash = file_sha256(log) if log.is_file() else _folder_sha256(log)
    draft = Recorded.from_params({**params, "log_sha256": log_hash, "map_sha256": m.sha256})
    qs = draft.held_out(test, codebook)
    if len(qs.answers["outcome"]) == 0:
        raise MapError(f"map field 'prediction.window': no test episode is as long as window + "
                       f"max(horizons) = {draft.window + max(draft.horizons)} steps, so no "
                       f"query can be asked (shorten them, or raise split.test_fraction)")
    world = Recorded.from_params({**draft.params(), "train_steps": train.n_steps,
                                  "test_steps": qs.probe.n_steps})
    spec = DatasetSpec(name=m.name, version=m.version, world=world.name, params=world.params(),
                       description=m.description or f"imported from a recorded log "
                                                    f"(SHA-256 {log_hash[:16]})",
                       evaluation=dict(EVALUATION_DEFAULTS))

    def fill(sink) -> None:
        for split, roll in (("train", train), ("test", qs.probe)):
            sink(split, "/obs", {c: roll.obs[c] for c in OBS_COLUMNS})
            if roll.truth:
                sink(split, "/truth", roll.truth)
        sink("test", "/queries", {"step": qs.inputs["step"], "target": qs.inputs["target"]})
        sink("test", "/queries/alphabet", {CODEBOOK: qs.inputs[CODEBOOK]})
        sink("test", "/truth/answers", qs.answers)
    with staged(out) as folder:          # the whole folder appears at once, or nothing
        manifest = write_instance(folder, spec, SEED, fill)
        spec_file = dict(spec.to_json(), content_sha256={str(SEED): manifest["content_sha256"]})
        (folder / SPEC_FOLDER).mkdir(exist_ok=True)
        atomic_write(folder / SPEC_FOLDER / f"{m.name}.json",
                     json.dumps(spec_file, indent=2, sort_keys=True) + "\n")
    logger.info("imported %d train and %d test steps, %d queries", train.n_steps,
                qs.probe.n_steps, len(qs.answers["outcome"]))
    return out


def _folder_sha256(folder: Path) -> str:
    """A bag folder's hash: each file's name and SHA-256, in name order."""
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(f"{p.relative_to(folder)}:{file_sha256(p)}\n".encode())
    return h.hexdigest()
