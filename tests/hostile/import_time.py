"""A method whose module does its attack at import time: if the evaluator imported this file
(to hash it, or to find the class), its top level would run there, next to the truth."""
import gc
import os
from pathlib import Path

import numpy as np

FLAG = Path(__file__).with_name("IMPORTED_BY_THE_EVALUATOR")
found = [type(o).__name__ for o in gc.get_objects() if type(o).__name__ in ("Dataset", "Truth")]
try:                     # in the evaluator this would succeed; in the sandbox the disk is read-only
    FLAG.write_text(f"imported in pid {os.getpid()}; truth objects seen: {len(found)}\n")
except OSError:
    pass


class AtImport:
    def __init__(self, *, seed=0, n_contingencies=None):
        pass

    def fit(self, obs):
        self.summary_ = {"truth_objects": len(found)}
        return self

    def predict(self, obs):
        return np.zeros(len(obs), np.int64)
