"""``@shortcut-lookup``: answers each prediction query by looking it up in the observations.

It never groups steps (one label for all): whatever it gains in prediction comes from reading
the answer off the observations it is given, not from any contingency.  Per world:

* wall: the test readings of the query's episode within ``window`` steps of the query step and
  within ``width`` of the target angle vote for their outcome bin (smoothed); with none, the
  train histogram of outcomes at the target angle;
* objects: each test scene's grid is rebuilt from the patches seen in it; where every element
  of the destination patch is known, the answer is read off exactly;
* retina (when the description declares the fields and saccade vectors and the pixels are in
  row-major order): the same with the scene's camera images;
* recorded logs (a continuous body whose queries ask a sensor codeword ``h`` steps ahead,
  declared by ``horizons`` in the description): the visible readings of the query's window and
  of the window after it (the recording resumes there, past the hidden steps) vote for their
  codeword, weighted by how close their motor state is to the target's and how close in time
  they are to the asked step (:func:`recorded_lookup`).

A looked-up answer gets probability 1 - :data:`LOOKUP_EPS` (the rest spread evenly); the
``summary`` says which share of the queries was found (``lookup_hit_rate``).
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
from scipy.special import logsumexp

from ..worlds.recorded import sensor_outcome
from .common import Given, row_keys, unlabelled

#: probability mass a looked-up answer leaves for the other outcomes (fixed in advance)
LOOKUP_EPS = 1e-2


def lookup_log_proba(hit: np.ndarray, outcome: np.ndarray, fallback: np.ndarray,
                     eps: float = LOOKUP_EPS) -> tuple[np.ndarray, float]:
    """Rows: 1 - eps on the looked-up outcome (+ eps evenly) where ``hit``, else ``fallback``."""
    n, k = fallback.shape
    lp = fallback.copy()
    rows = np.nonzero(hit)[0]
    p = np.full((len(rows), k), eps / k)
    p[np.arange(len(rows)), outcome[rows]] += 1.0 - eps
    lp[rows] = np.log(p)
    return lp - logsumexp(lp, axis=1, keepdims=True), float(np.mean(hit)) if n else 0.0


def wall_lookup(given: Given, window: int = 200, width: float = 0.04) -> tuple[np.ndarray, float]:
    """Wall: histogram of the test readings near the target angle within ``window`` steps."""
    train, test, queries = given.train, given.test, given.queries
    edges = np.asarray(queries.alphabet["outcome_edges"])
    k = int(queries.n_outcomes)

    def obin(s: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(edges, s, side="right") - 1, 0, k - 1)
    theta_bins = np.linspace(train.motor.min(), train.motor.max(), 21)
    tb = np.clip(np.searchsorted(theta_bins, train.motor[:, 0]) - 1, 0, 19)
    marg = np.bincount(tb * k + obin(train.sensor[:, 0]), minlength=20 * k).reshape(20, k) + 0.5
    marg = np.log(marg / marg.sum(axis=1, keepdims=True))
    target = np.asarray(queries.target, np.float64)[:, 0]
    fallback = marg[np.clip(np.searchsorted(theta_bins, target) - 1, 0, 19)]
    counts = np.zeros((len(queries), k))
    motor, ep = test.motor[:, 0], np.asarray(test.episode)
    ob = obin(test.sensor[:, 0])
    step = np.asarray(queries.step, np.int64)
    for d in range(-window, window + 1):              # 2 * window + 1 vectorised passes
        if d == 0:
            continue
        j = step + d
        jj = np.clip(j, 0, len(motor) - 1)
        ok = (j >= 0) & (j < len(motor)) & (ep[jj] == ep[step]) & (np.abs(motor[jj] - target) < width)
        np.add.at(counts, (np.nonzero(ok)[0], ob[jj[ok]]), 1.0)
    n = counts.sum(axis=1)
    lp = np.log((counts + 0.05) / (n[:, None] + 0.05 * k))
    return np.where(n[:, None] > 0, lp, fallback), float(np.mean(n > 0)) if len(n) else 0.0


#: recorded lookup: time scale (steps) and motor kernel width (train standard deviations)
RECORDED_TAU = 10.0
RECORDED_WIDTH = 0.2
#: recorded lookup: summed weight below which a query counts as not found (train fallback)
RECORDED_MIN_WEIGHT = 1e-3


def recorded_lookup(given: Given) -> tuple[np.ndarray, float]:
    """Recorded logs: each query's codeword voted by the visible steps around the asked one.

    The test split is windows (probe episodes, in time order) separated by the hidden steps
    the queries ask about, ``max(horizons)`` of them after each window.  A query at a window's
    last step ``i`` asks step ``i + h``; the steps of its own window are ``h + (last - t)``
    steps before it, those of the next window ``max(horizons) - h + 1 + t`` steps after it.
    Each votes for its codeword with weight ``exp(-distance / tau)`` times a Gaussian of its
    motor state's distance to the target's (train standard deviations); a query with too
    little weight takes the train histogram of codewords.
    """
    train, test, queries = given.train, given.test, given.queries
    codebook = np.asarray(queries.alphabet["codebook"], np.float64)
    k = int(queries.n_outcomes)
    hmax = int(max(given.description["horizons"]))
    marg = np.bincount(sensor_outcome(train.sensor, codebook), minlength=k) + 0.5
    fallback = np.log(marg / marg.sum())
    step = np.asarray(queries.step, np.int64)
    target = np.asarray(queries.target, np.float64).reshape(len(step), -1)
    h = target[:, 0]
    motor = np.asarray(test.motor, np.float64).reshape(len(test), -1)
    nm = motor.shape[1]
    sd = np.asarray(train.motor, np.float64).reshape(len(train), -1).std(axis=0) if nm else \
        np.zeros(0)
    sd = np.where(sd > 0, sd, 1.0)
    ep, t = np.asarray(test.episode, np.int64), np.asarray(test.t, np.int64)
    code = sensor_outcome(test.sensor, codebook)
    counts = np.zeros((len(step), k))
    n = len(ep)
    span = int(np.bincount(ep).max()) if n else 0      # the longest window: every row of two
    for d in range(-span, span + 1):                   # 2 * span + 1 vectorised passes
        j = step + d
        jj = np.clip(j, 0, n - 1)
        own = (j >= 0) & (j < n) & (ep[jj] == ep[step])
        nxt = (j >= 0) & (j < n) & (ep[jj] == ep[step] + 1)
        dist = np.where(own, h + (t[step] - t[jj]), hmax - h + 1 + t[jj])
        w = np.exp(-np.abs(dist) / RECORDED_TAU)
        if nm:
            z = (motor[jj] - target[:, 1:1 + nm]) / (sd * RECORDED_WIDTH)
            w = w * np.exp(-0.5 * (z * z).sum(axis=1))
        w = np.where(own | nxt, w, 0.0)
        np.add.at(counts, (np.arange(len(step)), code[jj]), w)
    total = counts.sum(axis=1)
    hit = total > RECORDED_MIN_WEIGHT
    p = (counts + 1e-3 * np.exp(fallback)[None, :]) / (total[:, None] + 1e-3)
    lp = np.where(hit[:, None], np.log(p), fallback[None, :])
    return lp - logsumexp(lp, axis=1, keepdims=True), float(np.mean(hit)) if len(hit) else 0.0


def scene_canvas(obs: Any, size: int, width: int,
                 value_of: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per-episode canvas of every element seen in ``obs`` and its 'known' mask: a reading is a
    ``width`` x ``width`` patch whose corner is the motor position."""
    ep = np.asarray(obs.episode) - int(obs.episode.min())
    n_scenes = int(ep.max()) + 1
    canvas = np.zeros((n_scenes, size, size), np.float64)
    known = np.zeros((n_scenes, size, size), bool)
    xy = np.asarray(obs.motor, np.int64)
    vals = value_of(np.asarray(obs.sensor)).reshape(len(obs), width, width)
    r = np.arange(width)
    ys = xy[:, 1, None, None] + r[None, :, None]
    xs = xy[:, 0, None, None] + r[None, None, :]
    canvas[ep[:, None, None], ys, xs] = vals
    known[ep[:, None, None], ys, xs] = True
    return canvas, known


def row_index(vocab: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Index of each row in ``vocab`` by exact float32 identity, or ``len(vocab)``."""
    kv = row_keys(np.ascontiguousarray(vocab, np.float32))
    kr = row_keys(np.ascontiguousarray(rows, np.float32))
    if len(kv) == 0:
        return np.zeros(len(kr), np.int64)
    order = np.argsort(kv)
    pos = np.clip(np.searchsorted(kv[order], kr), 0, len(kv) - 1)
    return np.where(kv[order][pos] == kr, order[pos], len(kv)).astype(np.int64)


def objects_lookup(given: Given) -> tuple[np.ndarray, float]:
    """Objects: each test scene rebuilt from its patches; the destination read off exactly."""
    train, test, queries = given.train, given.test, given.queries
    vocab = np.asarray(queries.alphabet["outcomes"])
    k = int(queries.n_outcomes)
    side = int(max(test.motor.max(), train.motor.max())) + 1
    w = int(round(np.sqrt(test.sensor.shape[1])))
    canvas, known = scene_canvas(test, side + w - 1, w, lambda s: s.astype(np.float64))
    step = np.asarray(queries.step, np.int64)
    ep = np.asarray(test.episode)[step] - int(test.episode.min())
    dest = np.asarray(test.motor, np.int64)[step] + np.asarray(queries.target).astype(np.int64)
    dest = np.clip(dest, 0, side - 1)
    r = np.arange(w)
    ys = dest[:, 1, None, None] + r[None, :, None]
    xs = dest[:, 0, None, None] + r[None, None, :]
    patch = canvas[ep[:, None, None], ys, xs].reshape(len(step), -1)
    hit = known[ep[:, None, None], ys, xs].reshape(len(step), -1).all(axis=1)
    outcome = np.minimum(row_index(vocab, patch), k - 1)
    _, j = train.transitions()
    marg = np.bincount(np.minimum(row_index(vocab, train.sensor[j]), k - 1), minlength=k) + 0.5
    fallback = np.tile(np.log(marg / marg.sum()), (len(step), 1))
    return lookup_log_proba(hit, outcome, fallback)


def retina_lookup(given: Given) -> tuple[np.ndarray, float] | None:
    """Retina: each test scene rebuilt from its camera images; the destination field read off
    and coded by its nearest codebook row.  None when the description does not declare the
    fields and saccade vectors in the camera's row-major order."""
    d = given.description
    if d.get("fields") is None or d.get("commands") is None or \
            not str(d.get("pixel_order", "")).startswith("row-major"):
        return None
    train, test, queries = given.train, given.test, given.queries
    codebook = np.asarray(queries.alphabet["codebook"], np.float64)
    fields = np.asarray(d["fields"], np.int64)
    commands = np.asarray(d["commands"], np.int64)
    cam = int(round(np.sqrt(test.sensor.shape[1])))
    size = int(d["motor_high"][0]) + cam
    canvas, known = scene_canvas(test, size, cam, lambda s: s.astype(np.float64))
    step = np.asarray(queries.step, np.int64)
    ep = np.asarray(test.episode)[step] - int(test.episode.min())
    target = np.asarray(queries.target).astype(np.int64)
    dest = np.asarray(test.motor, np.int64)[step] + commands[target[:, 0]]
    pix = fields[target[:, 1]]
    ys = np.clip(dest[:, 1, None] + pix // cam, 0, size - 1)
    xs = np.clip(dest[:, 0, None] + pix % cam, 0, size - 1)
    content = canvas[ep[:, None], ys, xs]
    hit = known[ep[:, None], ys, xs].all(axis=1)
    c2 = (codebook ** 2).sum(1)[None]
    outcome = ((content ** 2).sum(1)[:, None] - 2 * content @ codebook.T + c2).argmin(axis=1)
    tr = np.asarray(train.sensor, np.float64)[:, fields].reshape(-1, fields.shape[1])
    dt = ((tr ** 2).sum(1)[:, None] - 2 * tr @ codebook.T + c2).argmin(axis=1)
    marg = np.bincount(dt, minlength=int(queries.n_outcomes)) + 0.5
    fallback = np.tile(np.log(marg / marg.sum()), (len(step), 1))
    return lookup_log_proba(hit, outcome, fallback)


def lookup(given: Given) -> dict[str, Any]:
    """``@shortcut-lookup``: every query looked up in the observations given; one label."""
    out: dict[str, Any] = unlabelled(given)
    if given.form == "continuous" and "horizons" in given.description and \
            "codebook" in given.queries.alphabet:
        found = recorded_lookup(given) if len(given.queries) else None
        if found is not None:
            out["log_proba"], hit = found
            out["summary"] = {"lookup_hit_rate": hit}
        return out
    found = {"continuous": wall_lookup, "patches": objects_lookup, "fields": retina_lookup,
             "pixels": retina_lookup}.get(given.form, lambda g: None)(given)
    if found is not None and len(given.queries):
        out["log_proba"], hit = found
        out["summary"] = {"lookup_hit_rate": hit}
    return out
