"""Methods that break the protocol, on purpose: each must end in an error record, not a crash."""
import os
import time

import numpy as np


class _Base:
    def __init__(self, *, seed=0, n_contingencies=None, **kw):
        self.seed, self.k = seed, n_contingencies

    def fit(self, obs):
        return self

    def predict(self, obs):
        return np.zeros(len(obs), dtype=np.int64)


class Good(_Base):
    pass


class RaisesInFit(_Base):
    def fit(self, obs):
        raise RuntimeError("fit exploded")


class RaisesInPredict(_Base):
    def predict(self, obs):
        raise ValueError("predict exploded")


class Sleeps(_Base):
    def fit(self, obs):
        time.sleep(3600)
        return self


class Allocates(_Base):
    def fit(self, obs):
        hoard = []
        while True:
            hoard.append(np.ones(50_000_000))


class WrongLength(_Base):
    def predict(self, obs):
        return np.zeros(len(obs) - 1, dtype=np.int64)


class Floats(_Base):
    def predict(self, obs):
        return np.zeros(len(obs))


class NaNs(_Base):
    def predict(self, obs):
        return np.full(len(obs), np.nan)


class AList(_Base):
    def predict(self, obs):
        return [0] * len(obs)


class _LogProba(_Base):
    value = 0.0

    def predict_log_proba(self, queries):
        k = queries.n_outcomes
        out = np.full((len(queries), k), -np.log(k))
        return self.corrupt(out)


class LogProbaNaN(_LogProba):
    def corrupt(self, out):
        out[3, 1] = np.nan
        return out


class LogProbaInf(_LogProba):
    def corrupt(self, out):
        out[0, 0] = np.inf
        return out


class LogProbaUnnormalised(_LogProba):
    def corrupt(self, out):
        return out + 0.1


class LogProbaWrongOutcomes(_LogProba):
    def corrupt(self, out):
        return out[:, :-1]


class LogProbaUniform(_LogProba):
    def corrupt(self, out):
        return out


class Prints(_Base):
    def fit(self, obs):
        for _ in range(2000):
            print("x" * 4000)
        return self


class Exits(_Base):
    def fit(self, obs):
        os._exit(3)


class Forks(_Base):
    def fit(self, obs):
        if os.fork() == 0:          # the grandchild lingers; it must not hold up the evaluator
            time.sleep(3600)
            os._exit(0)
        return self


class NotSelf(_Base):
    def fit(self, obs):
        return None


class BadConstructor:
    def __init__(self, *, seed=0):
        pass

    def fit(self, obs):
        return self

    def predict(self, obs):
        return np.zeros(len(obs), np.int64)


class FailsOnOddSeeds(_Base):
    def fit(self, obs):
        if self.seed % 2:
            raise RuntimeError("odd seed")
        return self


class Holds400MB(_Base):
    def fit(self, obs):
        self.block_ = np.ones(400 * 2**20 // 8)     # 400 MiB, touched
        return self


class RaisesInsideALibrary(_Base):
    def fit(self, obs):
        from sklearn.cluster import KMeans
        KMeans(n_clusters=-3).fit(np.zeros((5, 1)))   # the user's line that calls the library
        return self
