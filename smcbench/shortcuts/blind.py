"""Shortcuts blind to all but one thing: the description, the sensor, or the clock.

* ``@shortcut-description`` reads only ``description`` and the command ids, never a sensor
  value: where the description declares the sensor's geometry and the commands' vectors
  (retina's ``fields`` and ``commands``), the visual-field map they imply; one label per step.
* ``@shortcut-sensor`` reads the sensor values alone (no motor, no order, no episode): the most
  stable of the sensor-only single-reading clusterings (:data:`.static.SENSOR_ONLY`).
* ``@shortcut-time`` reads the time and episode indices alone: each episode cut into k
  contiguous blocks of equal length.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .common import Given, unlabelled
from .static import SENSOR_ONLY, CandidatePool, static


def geometric_map(description: Mapping[str, Any]) -> np.ndarray | None:
    """The visual-field map implied by declared field pixels and saccade vectors, or None.

    Field b sees after saccade q what field a saw before it when b's pixels shifted by the
    saccade are a's pixels (-1 where no field does).  Uses only ``description``.
    """
    if description.get("fields") is None or description.get("commands") is None:
        return None
    fields = np.asarray(description["fields"], np.int64)
    commands = np.asarray(description["commands"], np.int64)
    if fields.ndim != 2 or commands.ndim != 2 or commands.shape[1] != 2:
        return None
    side = int(round(np.sqrt(len(description.get("sensor_names") or []))))
    if side * side != len(description.get("sensor_names") or []):
        return None
    ys, xs = fields // side, fields % side                        # (n_fields, n_pixels)
    ny = ys[None, :, :] + commands[:, 1, None, None]              # (n_cmd, n_fields, n_pixels)
    nx = xs[None, :, :] + commands[:, 0, None, None]
    inside = ((nx >= 0) & (nx < side) & (ny >= 0) & (ny < side)).all(axis=2)
    moved = np.sort(ny * side + nx, axis=2)                       # field b's pixels, shifted
    target = np.sort(fields, axis=1)                              # field a's pixels
    same = (moved[:, :, None, :] == target[None, None, :, :]).all(axis=3) & inside[:, :, None]
    return np.where(same.any(axis=2), same.argmax(axis=2), -1).astype(np.int64)


def description_only(given: Given) -> dict[str, Any]:
    """``@shortcut-description``: the map the declared geometry implies; one label."""
    out = unlabelled(given)
    fmap = geometric_map(given.description)
    if fmap is not None:
        out["visual_field_map"] = fmap
    return out


def sensor_only(given: Given, pool: CandidatePool | None = None) -> dict[str, Any]:
    """``@shortcut-sensor``: the most stable clustering of the sensor values alone (``pool``:
    the static candidates already fitted on ``given``'s readings)."""
    return static(given, SENSOR_ONLY, pool)


def time_only(given: Given) -> dict[str, Any]:
    """``@shortcut-time``: k contiguous blocks of each episode's steps."""
    k = given.k

    def blocks(obs: Any) -> np.ndarray:
        t = np.asarray(obs.t, np.int64)
        ep = np.unique(np.asarray(obs.episode), return_inverse=True)[1]
        span = np.maximum(np.bincount(ep, minlength=int(ep.max(initial=0)) + 1), 1)[ep]
        return np.minimum(t * k // span, k - 1).astype(np.int64)
    return {"labels_train": blocks(given.train), "labels_test": blocks(given.test)}
