"""The built-in shortcut suite: reference rows that by construction cannot discover
contingencies, computed by the evaluator on every dataset and scored like a method.

Each shortcut receives exactly what a submitted method receives (:class:`.common.Given`) and
nothing else, and is a deterministic function of it and the evaluation seed:

* ``@shortcut-static`` — the most stable clustering of single readings (:mod:`.static`, its
  candidates in :mod:`.candidates`); the evaluator also publishes the best candidate on the
  test truth as ``@shortcut-static-best`` (an envelope, not a method: it reads truth, so it
  lives in :mod:`smcbench.evaluation.references`, not in this suite);
* ``@shortcut-lookup`` — prediction queries looked up in the observations (:mod:`.lookup`);
* ``@shortcut-description`` — the description and command ids only (:mod:`.blind`);
* ``@shortcut-sensor`` — sensor values alone (:mod:`.blind`);
* ``@shortcut-time`` — time and episode indices alone (:mod:`.blind`).

A dataset is certified when every shortcut stays well below the methods that use the
sensorimotor structure (:mod:`smcbench.certification`).
"""
from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np

from .blind import description_only, sensor_only, time_only
from .common import Given
from .lookup import lookup
from .static import CandidatePool, static

#: the suite, by reference-row name
SHORTCUTS: dict[str, Callable[[Given], dict[str, Any]]] = {
    "@shortcut-static": static,
    "@shortcut-lookup": lookup,
    "@shortcut-description": description_only,
    "@shortcut-sensor": sensor_only,
    "@shortcut-time": time_only,
}


#: the shortcuts that choose among the static candidates (they accept a :class:`CandidatePool`)
POOLED = ("@shortcut-static", "@shortcut-sensor")


def shortcut_outputs(name: str, given: Given, structure_free: Mapping[str, np.ndarray],
                     pool: CandidatePool | None = None) -> dict[str, Any]:
    """Outputs of shortcut ``name``: what it returns over the world's structure-free outputs
    (a shortcut that draws no map keeps the world's empty map), labels as int64.  ``pool``:
    the static candidates already fitted on ``given``'s readings, for the :data:`POOLED` rows
    (the same outputs as without it, fitted once)."""
    out = dict(structure_free)
    out.update(SHORTCUTS[name](given, pool=pool) if name in POOLED and pool is not None
               else SHORTCUTS[name](given))
    out["labels_train"] = np.asarray(out["labels_train"], np.int64)
    out["labels_test"] = np.asarray(out["labels_test"], np.int64)
    return out


__all__ = ["POOLED", "SHORTCUTS", "CandidatePool", "Given", "shortcut_outputs"]
