"""Look-ups of a query's destination in the test observations: the leak the probe design closes.

Each function answers queries from the test observations alone (no truth, no model): the
outcome read at the destination if a test step shows it (``exact``), or at the visited state
nearest to it in the query's own episode (``nearest``).  :func:`lookup_bits` scores a look-up
as strongly as it can be scored: mixed with the marginal predictor at the mixing weight that is
best in hindsight, so a look-up that knows anything gains more than 0 bits and one that knows
nothing gains exactly 0.
"""
from __future__ import annotations

import numpy as np

from smcbench.worlds.objects import outcome_index

#: mixing weights of a look-up's answer against the marginal (1.0 = the marginal alone)
EPSILONS = np.r_[np.geomspace(1e-4, 0.5, 16), 1.0]


def episode_windows(episode: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """(n, L) indices of every step of each query step's episode, -1-padded (episodes are
    contiguous in the split)."""
    bounds = np.r_[0, np.nonzero(np.diff(episode))[0] + 1, len(episode)]
    e = np.searchsorted(bounds, steps, side="right") - 1
    start, stop = bounds[e], bounds[e + 1]
    width = int((stop - start).max())
    idx = start[:, None] + np.arange(width)[None, :]
    return np.where(idx < stop[:, None], idx, -1)


def lookup_bits(answer: np.ndarray, found: np.ndarray, truth: np.ndarray,
                marginal_lp: np.ndarray) -> tuple[float, float]:
    """(bits gained over the marginal at the best mixing weight, share of queries answered)."""
    right = (answer == truth) & found
    best = 0.0
    for eps in EPSILONS:
        p = np.where(found, (1 - eps) * right + eps * np.exp(marginal_lp), np.exp(marginal_lp))
        best = max(best, float(np.mean(np.log(p) - marginal_lp) / np.log(2)))
    return best, float(found.mean())


def wall(world, test, queries) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Exact: a step of the query's episode at the target angle; nearest: its step closest in
    angle to the target.  Answers are outcome bins."""
    win = episode_windows(test.episode, queries.step)
    motor = np.where(win >= 0, test.motor.reshape(-1)[np.maximum(win, 0)], np.inf)
    gap = np.abs(motor - queries.target.reshape(-1, 1))
    nn = win[np.arange(len(win)), gap.argmin(axis=1)]
    answer = world.outcome_bin(test.sensor.reshape(-1)[nn])
    return {"exact": (answer, gap.min(axis=1) < 1e-9), "nearest": (answer, np.ones(len(nn), bool))}


def objects(world, test, queries) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Exact: the destination patch rebuilt from the elements the query's scene showed (all
    nine seen); nearest: the patch read at the visited position nearest the destination."""
    k, g = world.sensor_size, world.grid
    vocab = queries.alphabet["outcomes"]
    dest = (test.motor[queries.step] + queries.target).astype(np.int64)
    exact_ans = np.full(len(dest), len(vocab))
    exact_ok = np.zeros(len(dest), bool)
    near_ans = np.full(len(dest), len(vocab))
    scene_of = test.episode[queries.step]
    for ep in np.unique(scene_of):                      # one rebuilt grid per queried scene
        steps = np.nonzero(test.episode == ep)[0]
        xy = test.motor[steps].astype(np.int64)
        values = np.zeros((g, g), test.sensor.dtype)
        seen = np.zeros((g, g), bool)
        patch = test.sensor[steps].reshape(-1, k, k)
        for i in range(k):
            for j in range(k):
                values[xy[:, 1] + i, xy[:, 0] + j] = patch[:, i, j]
                seen[xy[:, 1] + i, xy[:, 0] + j] = True
        q = np.nonzero(scene_of == ep)[0]
        ys = dest[q, 1, None, None] + np.arange(k)[None, :, None]
        xs = dest[q, 0, None, None] + np.arange(k)[None, None, :]
        exact_ok[q] = seen[ys, xs].all(axis=(1, 2))
        exact_ans[q] = outcome_index(vocab, values[ys, xs].reshape(len(q), -1),
                                     world.outcome_tolerance)
        d = np.abs(xy[None, :, :] - dest[q, None, :]).sum(axis=2)
        near_ans[q] = outcome_index(vocab, test.sensor[steps[d.argmin(axis=1)]],
                                    world.outcome_tolerance)
    return {"exact": (exact_ans, exact_ok), "nearest": (near_ans, np.ones(len(dest), bool))}


def _with_motor(obs, motor: np.ndarray):
    """``obs`` with its motor column replaced (the look-ups read positions from it)."""
    from dataclasses import replace
    return replace(obs, motor=motor)


def retina(world, test, queries, position=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Exact: field b of a step of the query's scene taken at the destination; nearest: field b
    at the visited position nearest the destination; rebuilt: field b's pixels at the
    destination pieced together from every image of the scene (the camera's geometry known).

    ``position``: the camera's positions, where the body hides them from the observations
    (given here from the truth: a look-up stronger than any method could make)."""
    if position is not None:
        test = _with_motor(test, np.asarray(position, np.float64))
    codebook = queries.alphabet["codebook"]
    sacc, field = queries.target[:, 0].astype(np.int64), queries.target[:, 1].astype(np.int64)
    dest = test.motor[queries.step].astype(np.int64) + world.commands[sacc]
    win = episode_windows(test.episode, queries.step)
    xy = np.where(win[..., None] >= 0, test.motor[np.maximum(win, 0)], 1e9)
    d = np.abs(xy - dest[:, None, :]).sum(axis=2)
    nn = win[np.arange(len(win)), d.argmin(axis=1)]
    pix = world.field_pixels()[field]
    codes = world.encode(codebook, test.sensor[nn[:, None], pix].astype(np.float64))
    # rebuilt: scene pixels seen by any image of the episode, read at the destination field
    c, f = world.camera, world.field
    off = world.field_offsets()[field]
    ys = dest[:, 1, None] + off[:, 1, None] + (np.arange(f * f) // f)[None, :]
    xs = dest[:, 0, None] + off[:, 0, None] + (np.arange(f * f) % f)[None, :]
    values = np.zeros(ys.shape)
    have = np.zeros(ys.shape, bool)
    for col in range(win.shape[1]):                     # the episode's images, one at a time
        st = win[:, col]
        ok = st >= 0
        r = ys - test.motor[np.maximum(st, 0), 1, None].astype(np.int64)
        q = xs - test.motor[np.maximum(st, 0), 0, None].astype(np.int64)
        inside = ok[:, None] & (r >= 0) & (r < c) & (q >= 0) & (q < c)
        img = test.sensor[np.maximum(st, 0)]
        got = np.take_along_axis(img, np.clip(r * c + q, 0, c * c - 1), axis=1)
        values = np.where(inside, got, values)
        have |= inside
    rebuilt = world.encode(codebook, values)
    return {"exact": (codes, d.min(axis=1) == 0), "nearest": (codes, np.ones(len(nn), bool)),
            "rebuilt": (rebuilt, have.all(axis=1))}


LOOKUPS = {"wall": wall, "objects": objects, "retina": retina}
