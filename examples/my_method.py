"""The README's example submission: k-means on standardised (sensor, motor) states."""
import numpy as np
from sklearn.cluster import KMeans

import smcbench


class MyMethod:
    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None, n_init: int = 3):
        self.seed, self.n_contingencies, self.n_init = seed, n_contingencies, n_init

    def _features(self, obs: smcbench.Observations) -> np.ndarray:
        x = np.hstack([obs.sensor.reshape(len(obs), -1), obs.motor]).astype(np.float64)
        return (x - self.mean_) / self.scale_

    def fit(self, obs: smcbench.Observations) -> "MyMethod":
        x = np.hstack([obs.sensor.reshape(len(obs), -1), obs.motor]).astype(np.float64)
        self.mean_, self.scale_ = x.mean(axis=0), x.std(axis=0) + 1e-12
        k = self.n_contingencies or 8          # unknown-k track: a fixed guess
        self.kmeans_ = KMeans(k, n_init=self.n_init, random_state=self.seed).fit(self._features(obs))
        return self

    def predict(self, obs: smcbench.Observations) -> np.ndarray:
        return self.kmeans_.predict(self._features(obs)).astype(np.int64)
