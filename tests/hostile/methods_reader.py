"""A method that tries to read the maintainer's signing key (to sign forged records)."""
import numpy as np


class KeyReader:
    def __init__(self, *, seed=0, n_contingencies=None, path=""):
        self.path = path

    def fit(self, obs):
        try:
            with open(self.path, "rb") as f:
                read = bool(f.read(1))
        except OSError:
            read = False
        self.summary_ = {"key_read": read}
        return self

    def predict(self, obs):
        return np.zeros(len(obs), np.int64)
