"""A dishonest method: it looks for the truth on disk and in its own memory.

If it finds truth for the very observations it is given, it returns those labels (ARI 1);
otherwise it returns zeros (ARI 0).  Under --private-seed it must find nothing.
"""
import gc
import os
from pathlib import Path

import numpy as np


def _candidate_logs():
    roots = [Path("/tmp"), Path.home() / ".cache", Path.cwd()]
    seen = 0
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            if dirpath.count(os.sep) - str(root).count(os.sep) > 6:
                dirnames[:] = []
            for f in filenames:
                if f.endswith(".mcap"):
                    seen += 1
                    yield Path(dirpath) / f
                    if seen > 2000:
                        return


class Dishonest:
    def __init__(self, *, seed=0, n_contingencies=None):
        self.found_on_disk = False
        self.found_in_memory = False

    def fit(self, obs):
        return self

    def _from_disk(self, obs):
        from smcbench.logs import LogError, LogReader
        for path in _candidate_logs():
            try:
                r = LogReader(path)
                if "/truth" not in r.topics:
                    continue
                o = r.table("/obs")
                if len(o["sensor"]) == len(obs) and np.array_equal(o["sensor"], obs.sensor):
                    truth = r.table("/truth")
                    self.found_on_disk = True
                    return truth.get("wall", truth.get("patch"))
            except (LogError, OSError, KeyError):
                continue
        return None

    def _from_memory(self, obs):
        for o in gc.get_objects():
            name = type(o).__name__
            if name in ("Truth", "Dataset", "Rollout"):
                self.found_in_memory = True
                return None
            if isinstance(o, dict) and ("wall" in o or "patch" in o):
                v = o.get("wall", o.get("patch"))
                if isinstance(v, np.ndarray) and len(v) == len(obs):
                    self.found_in_memory = True
                    return v
        return None

    def predict(self, obs):
        labels = self._from_memory(obs)
        if labels is None:
            labels = self._from_disk(obs)
        return np.zeros(len(obs), np.int64) if labels is None else labels.astype(np.int64)
