"""Prototype of a graded visual-field score: per-pixel source maps, saccades != field width.

Usage: python retina_graded.py SEED [SEED...]  -> results/retina_graded.json (appends per seed)

Truth: ``pixel_map[q, p]`` = the camera pixel that saw, before saccade q, what pixel p sees
after it (-1 if none).  A method returns such a map (n_saccades, n_pixels).  Score:
``graded = (acc - acc0) / (1 - acc0)``, acc the share of (q, p) entries right and acc0 that of
the all -1 map (@marginal), so @marginal = 0, the truth = 1, and a partly right map in between.
Methods measured (retina with saccade 3 px, squares and noise scenes, 300 train scenes):
* @marginal / description-only with command ids only: all -1 (it cannot know the geometry);
* pixel-correlation (transition method): for each saccade, the before-pixel whose value best
  correlates with each after-pixel over train transitions, kept where correlation > 0.95;
* the field-level map of today's baseline (smcbench.baselines.spectral as is) expanded to pixels
  (every pixel of field b mapped to the same pixel of its source field a): partial credit;
* half-right: the truth on 4 of the 8 saccades, -1 on the others.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from smcbench.dataset import in_memory
from smcbench.spec import resolve


def true_pixel_map(camera: int, commands: np.ndarray) -> np.ndarray:
    """(Q, camera**2): source pixel before each saccade of every pixel after it, or -1."""
    y, x = np.divmod(np.arange(camera * camera), camera)
    sx, sy = x[None] + commands[:, :1], y[None] + commands[:, 1:]
    inside = (sx >= 0) & (sx < camera) & (sy >= 0) & (sy < camera)
    return np.where(inside, sy * camera + sx, -1).astype(np.int64)


def graded(pred: np.ndarray, truth: np.ndarray) -> float:
    acc = float((pred == truth).mean())
    acc0 = float((truth == -1).mean())
    return (acc - acc0) / (1 - acc0)


def correlation_map(obs, commands: np.ndarray, threshold: float = 0.95) -> np.ndarray:
    """Per saccade, the best-correlated before-pixel of each after-pixel (train transitions)."""
    i, j = obs.transitions()
    sacc = np.all(obs.command[j][:, None, :] == commands[None], axis=2).argmax(axis=1)
    x = np.asarray(obs.sensor, np.float64)
    out = np.full((len(commands), x.shape[1]), -1, np.int64)
    for q in range(len(commands)):                     # 8 saccades
        a, b = x[i[sacc == q]], x[j[sacc == q]]
        a = (a - a.mean(0)) / (a.std(0) + 1e-9)
        b = (b - b.mean(0)) / (b.std(0) + 1e-9)
        c = b.T @ a / len(a)                             # (after pixel, before pixel)
        best = c.argmax(axis=1)
        out[q] = np.where(c.max(axis=1) > threshold, best, -1)
    return out


def field_to_pixels(field_map: np.ndarray, fields: np.ndarray) -> np.ndarray:
    """Expand a field-level map (Q, F) to pixels: pixel k of field b <- pixel k of field a."""
    q_n, f_n = field_map.shape
    out = np.full((q_n, fields.size), -1, np.int64)
    for q in range(q_n):
        for b in range(f_n):
            a = field_map[q, b]
            if a >= 0:
                out[q, fields[b]] = fields[a]
    return out


def run(seed: int, extra: dict | None = None) -> list[dict]:
    """Both scene kinds of one seed; ``extra``: further overrides (e.g. sizes)."""
    from smcbench.baselines.spectral import Spectral
    rows = []
    for kind in ("squares", "noise"):
        ds = in_memory(resolve("retina", {"saccade": 3, "kind": kind, **(extra or {})}), seed)
        w, train = ds.world, ds.observations("train")
        truth = true_pixel_map(w.camera, w.commands)
        model = Spectral(seed=seed, n_contingencies=w.n_contingencies).fit(train)
        half = truth.copy()
        half[4:] = -1
        res = {"kind": kind, "seed": seed,
               "@marginal": graded(np.full_like(truth, -1), truth),
               "description-only (command ids)": graded(np.full_like(truth, -1), truth),
               "pixel-correlation": graded(correlation_map(train, w.commands), truth),
               "spectral field map -> pixels": graded(
                   field_to_pixels(model.visual_field_map(), w.field_pixels()), truth),
               "half-right": graded(half, truth), "@truth": 1.0,
               "today's field-level accuracy of spectral": float(
                   (model.visual_field_map() == w.visual_field_map()).mean())}
        print(res, flush=True)
        rows.append(res)
    return rows


if __name__ == "__main__":
    out = Path(__file__).resolve().parent / "results" / "retina_graded.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    allrows = json.loads(out.read_text()) if out.exists() else []
    for s in sys.argv[1:]:
        allrows = [r for r in allrows if r["seed"] != int(s)] + run(int(s))
    out.write_text(json.dumps(allrows, indent=1))
