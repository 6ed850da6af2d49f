"""Clone-structured cognitive graph (CSCG) as an smcbench submission.

George et al., "Clone-structured graph representations enable flexible learning and vicarious
evaluation of cognitive maps", Nature Communications 12, 2392 (2021); Raju et al., "Space is a
latent sequence: a theory of the hippocampus", Science Advances 10, eadm8470 (2024).

Observations are discretised into symbols and motor changes into actions; a cloned HMM with
action-conditioned transitions (:class:`ClonedHMM`) is learned by EM on the train split; the
contingencies are the paper's spectral partition of the learned clone graph (expected clone
transitions summed over actions), and each step is labelled by the group of highest posterior
mass among its clones (forward-backward over its episode).

* continuous body (the wall): symbols = k-means codes of standardised ``(sensor, motor)``;
  actions = "no move" or a quantile bin of the motor change.  ``predict_log_proba`` answers
  "what will I read at theta*?" from the step's group posterior and the outcome statistics of
  each group per motor bin, pooled over train with posterior weights.
* discrete displacements over patches (the objects): symbols = k-means codes of the patch
  (a seeded subsample fits the codebook, so sensor noise is handled as on the clean world);
  actions = the displacement when no coordinate exceeds ``local_step``, else one "jump"
  action.  No ``predict_log_proba``: the evaluator scores the predictor the labels imply.
* the retina (receptive fields, or pixels and command ids): not modelled; the submission runs the
  paper's pipeline there (``_fallback.py``) and its ``summary_`` says ``"model": FALLBACK``:
  those records are the paper's pipeline's numbers, not the CSCG's.
"""
from __future__ import annotations

import numpy as np

import smcbench
from smcbench import graph, partition
from smcbench.states import KMeansStates, sensorimotor_features, sensorimotor_form

from ._clone_hmm import ClonedHMM
from ._fallback import FallbackMixin


def decorrelation_lag(motor: np.ndarray, episode: np.ndarray, threshold: float,
                      max_lag: int) -> int:
    """First lag whose within-episode autocorrelation of the motor is below ``threshold``
    (``max_lag`` if none is)."""
    m = np.asarray(motor, dtype=np.float64).reshape(len(motor), -1)
    m = (m - m.mean(axis=0)) / np.maximum(m.std(axis=0), 1e-12)
    for lag in range(1, max_lag + 1):
        same = episode[lag:] == episode[:-lag]
        if same.sum() < 2 or float(np.mean(m[:-lag][same] * m[lag:][same])) < threshold:
            return lag
    return max_lag


class CSCG(FallbackMixin):
    """Action-conditioned cloned HMM, EM-learned; contingencies = spectral groups of its clones.

    Hyper-parameters: ``n_symbols`` observation codes, ``n_clones`` clones per code,
    ``n_action_bins`` quantile bins of a continuous motor change (plus "no move"),
    ``local_step`` (patches: the largest displacement coordinate kept as its own action),
    ``n_iter`` / ``tol`` / ``pseudocount`` of EM, ``k_max`` of the unknown-k eigengap,
    ``context_bins`` motor bins of the wall's outcome model, ``fit_sample`` rows of the
    patch codebook's k-means; ``own_predictor`` False leaves the wall's queries to the
    predictor the labels imply.
    """

    def __init__(self, *, seed: int = 0, n_contingencies: int | None = None,
                 n_symbols: int = 430, n_clones: int = 3, n_action_bins: int = 4,
                 local_step: int = 3, n_iter: int = 40, tol: float = 1e-4,
                 pseudocount: float = 1e-3, k_max: int = 60, context_bins: int = 20,
                 fit_sample: int = 100_000, own_predictor: bool = True):
        self.seed = seed
        self.n_contingencies = n_contingencies
        self.n_symbols = n_symbols
        self.n_clones = n_clones
        self.n_action_bins = n_action_bins
        self.local_step = local_step
        self.n_iter = n_iter
        self.tol = tol
        self.pseudocount = pseudocount
        self.k_max = k_max
        self.context_bins = context_bins
        self.fit_sample = fit_sample
        self.own_predictor = own_predictor

    # -- discretisation -------------------------------------------------------------------------
    def _symbols(self, obs: smcbench.Observations) -> np.ndarray:
        if self.form_ == "continuous":
            return self.codes_.transform(sensorimotor_features(obs))
        return self.codes_.transform(obs.sensor.reshape(len(obs), -1).astype(np.float64))

    def _actions(self, obs: smcbench.Observations) -> np.ndarray:
        """Action taken from each step to the next (the next step's command; 0 at the end)."""
        cmd = np.asarray(obs.command, dtype=np.float64).reshape(len(obs), -1)
        nxt = np.vstack([cmd[1:], np.zeros((1, cmd.shape[1]))])
        if self.form_ == "continuous":
            # per motor: 0 = no move, 1.. = quantile bin of the change; mixed radix over motors
            digits = np.where(nxt == 0, 0, 1 + np.stack(
                [np.searchsorted(e, nxt[:, m]) for m, e in enumerate(self.action_edges_)], axis=1))
            return (digits * (self.n_action_bins + 1) ** np.arange(cmd.shape[1])).sum(axis=1)
        s = self.local_step
        local = np.abs(nxt).max(axis=1) <= s
        d = np.rint(nxt).astype(np.int64) + s
        return np.where(local, d[:, 0] * (2 * s + 1) + d[:, 1], (2 * s + 1) ** 2).astype(np.int64)

    def _fit_actions(self, obs: smcbench.Observations) -> int:
        cmd = np.asarray(obs.command, dtype=np.float64).reshape(len(obs), -1)
        if self.form_ == "continuous":
            q = np.linspace(0, 1, self.n_action_bins + 1)[1:-1]
            self.action_edges_ = [np.quantile(c[c != 0], q) if np.any(c != 0) else np.zeros(len(q))
                                  for c in cmd.T]
            return (self.n_action_bins + 1) ** cmd.shape[1]
        if cmd.shape[1] != 2:
            raise ValueError(f"CSCG: a patch body needs 2-D displacements, got {cmd.shape[1]}-D")
        return (2 * self.local_step + 1) ** 2 + 1

    # -- protocol ---------------------------------------------------------------------------------
    def fit(self, obs: smcbench.Observations) -> "CSCG":
        """Discretise, learn the cloned HMM by EM, partition its clone graph."""
        self._check_params()
        self.form_ = sensorimotor_form(obs.description)
        if self._fit_fallback(obs, own_forms=("continuous", "patches")):
            return self
        rng = np.random.default_rng(self.seed)
        if self.form_ == "continuous":
            self.codes_ = KMeansStates(self.n_symbols, seed=self.seed).fit(sensorimotor_features(obs))
        else:
            x = obs.sensor.reshape(len(obs), -1).astype(np.float64)
            sample = x[rng.choice(len(x), min(len(x), self.fit_sample), replace=False)]
            self.codes_ = KMeansStates(self.n_symbols, seed=self.seed).fit(sample)
        n_actions = self._fit_actions(obs)
        sym, act = self._symbols(obs), self._actions(obs)
        self.hmm_ = ClonedHMM(self.n_symbols, n_actions, n_clones=self.n_clones,
                              pseudocount=self.pseudocount, n_iter=self.n_iter, tol=self.tol,
                              seed=self.seed).fit(sym, act, obs.episode)
        self._partition_clones()
        post = self.hmm_.posterior(sym, act, obs.episode)
        self.train_groups_ = self._group_posterior(sym, post)
        if self.form_ == "continuous":
            self._fit_outcome_model(obs)
        self.summary_ = {"n_symbols": int(self.n_symbols), "n_clones": int(self.n_clones),
                         "n_actions": int(n_actions), "n_triples": int(self.hmm_.n_triples_),
                         "em_iterations": int(self.hmm_.n_iter_),
                         "loglik_per_step": float(self.hmm_.loglik_[-1]) if self.hmm_.loglik_
                         else 0.0, "k": int(self.k_)}
        return self

    def predict(self, obs: smcbench.Observations) -> np.ndarray:
        """Each step's contingency: the group of largest posterior mass among its clones."""
        if self.fallback_model_ is not None:
            return self.fallback_model_.predict(obs)
        sym, act = self._symbols(obs), self._actions(obs)
        self.last_groups_ = self._group_posterior(sym, self.hmm_.posterior(sym, act, obs.episode))
        self.last_obs_len_ = len(obs)
        return self.last_groups_.argmax(axis=1).astype(np.int64)

    @property
    def predict_log_proba(self):
        """Wall: the queries' outcome distribution (see the module docstring); elsewhere None,
        so the evaluator scores the predictor the labels imply."""
        wall = getattr(self, "form_", None) == "continuous"
        return self._wall_log_proba if wall and self.own_predictor else None

    # -- partition -------------------------------------------------------------------------------
    def _partition_clones(self) -> None:
        """Spectral groups of the used clones; an unused clone joins the largest group."""
        counts = self.hmm_.clone_graph()
        used = np.flatnonzero(np.asarray((counts + counts.T).sum(axis=1)).ravel() > 1e-6)
        # the paper's graph: T row-normalised, affinity (T + T^T) / 2, on the used clones
        Wu = graph.symmetrize(graph.row_normalize(counts[used][:, used]))
        k = self.n_contingencies
        if k is None:
            k = partition.eigengap_k(Wu, min(self.k_max, len(used) - 2), self.seed)
        if len(used) < k + 2:
            raise ValueError(f"CSCG: only {len(used)} clones were used, too few for {k} groups")
        self.k_ = int(k)
        lab = partition.spectral_partition(Wu, self.k_, self.seed)
        groups = np.full(counts.shape[0], int(np.bincount(lab).argmax()), dtype=np.int64)
        groups[used] = lab
        self.clone_groups_ = groups

    def _group_posterior(self, sym: np.ndarray, post: np.ndarray) -> np.ndarray:
        """``(n, k)`` posterior mass of each group: clone posteriors summed by group."""
        C = self.n_clones
        g = self.clone_groups_[sym[:, None] * C + np.arange(C)[None]]
        n = len(sym)
        flat = np.bincount((np.arange(n)[:, None] * self.k_ + g).ravel(), weights=post.ravel(),
                           minlength=n * self.k_)
        return flat.reshape(n, self.k_)

    # -- the wall's outcome model ---------------------------------------------------------------
    def _context(self, motor: np.ndarray) -> np.ndarray:
        lo, hi = self.motor_range_
        edges = np.linspace(lo, hi, self.context_bins + 1)[1:-1]
        return np.searchsorted(edges, np.asarray(motor, dtype=np.float64).reshape(-1))

    def _fit_outcome_model(self, obs: smcbench.Observations) -> None:
        d = obs.description
        lo, hi = d.get("motor_low", [None])[0], d.get("motor_high", [None])[0]
        m = np.asarray(obs.motor, dtype=np.float64).reshape(len(obs), -1)[:, 0]
        self.motor_range_ = (float(m.min()) if lo is None else float(lo),
                             float(m.max()) if hi is None else float(hi))
        self.train_context_ = self._context(m)
        self.train_reading_ = np.asarray(obs.sensor, dtype=np.float64).reshape(len(obs), -1)[:, 0]
        self.train_episode_ = np.asarray(obs.episode)
        self.train_motor_ = m

    def _outcome_table(self, groups: np.ndarray, ctx: np.ndarray, out: np.ndarray,
                       n_out: int) -> np.ndarray:
        """Posterior-weighted counts ``(k, context_bins, n_out)``."""
        k, B = self.k_, self.context_bins
        idx = (ctx * n_out + out)[:, None] + (np.arange(k) * B * n_out)[None]
        return np.bincount(idx.ravel(), weights=groups.ravel(),
                           minlength=k * B * n_out).reshape(k, B, n_out)

    def _predict_table(self, groups: np.ndarray, ctx: np.ndarray, out: np.ndarray, n_out: int,
                       alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """Smoothed outcome laws per group and motor bin ``(k, B, n_out)``, and pooled over
        groups ``(B, n_out)`` (the motor bin alone)."""
        tab = self._outcome_table(groups, ctx, out, n_out)
        pooled = tab.sum(axis=0)
        return ((tab + alpha) / (tab.sum(axis=2, keepdims=True) + alpha * n_out),
                (pooled + alpha) / (pooled.sum(axis=1, keepdims=True) + alpha * n_out))

    def _choose_smoothing(self, out: np.ndarray, n_out: int) -> tuple[float, float]:
        """Additive smoothing ``alpha`` and the weight ``w`` of the motor-bin-only law in the
        mixture, chosen on train alone, on pairs that look like queries: the group posterior
        of step t asked about the reading of step t + L of its episode (L: the lag at which the
        motor's autocorrelation falls below 1/2, so the angle is an unrelated one); held-out
        log-likelihood over 5 contiguous blocks of pairs, each predicted from the others.
        Same-step pairs would reward overconfidence: a step's posterior has seen its own
        reading, a query's outcome has not been seen.  ``w`` > 0 hedges against groups that
        are confidently wrong."""
        ep = self.train_episode_
        lag = decorrelation_lag(self.train_motor_, ep, 0.5, 200)
        src = np.flatnonzero(ep[lag:] == ep[:-lag])
        dst = src + lag
        n = len(src)
        if n < 10:
            return 1.0, 0.5
        block = np.minimum(np.arange(n) * 5 // n, 4)
        alphas = 10.0 ** np.arange(-4, 3.5, 0.5)
        weights = np.array([0.0, 0.05, 0.1, 0.25, 0.5, 0.75, 1.0])
        score = np.zeros((len(alphas), len(weights)))
        for b in range(5):
            fit, held = src[block != b], block == b
            g, ctx, o = self.train_groups_[src[held]], self.train_context_[dst[held]], out[dst[held]]
            for i, alpha in enumerate(alphas):
                p, pooled = self._predict_table(self.train_groups_[fit], self.train_context_[fit],
                                                out[fit], n_out, alpha)
                q_group = np.einsum("nk,nk->n", g, p[:, ctx, o].T)
                q = (1 - weights[:, None]) * q_group[None] + weights[:, None] * pooled[ctx, o][None]
                score[i] += np.log(np.maximum(q, 1e-300)).sum(axis=1)
        i, j = np.unravel_index(int(score.argmax()), score.shape)
        return float(alphas[i]), float(weights[j])

    def _wall_log_proba(self, queries: smcbench.Queries) -> np.ndarray:
        """Each group's outcome law at theta* mixed by the step's group posterior, hedged with
        the motor-bin-only law (weights chosen on train)."""
        if getattr(self, "last_groups_", None) is None:
            raise ValueError("CSCG.predict_log_proba needs predict() on the test split first")
        n_out = int(queries.n_outcomes)
        edges = np.asarray(queries.alphabet["outcome_edges"], dtype=np.float64)
        out = np.clip(np.searchsorted(edges, self.train_reading_, side="right") - 1, 0, n_out - 1)
        self.alpha_, self.pooled_weight_ = self._choose_smoothing(out, n_out)
        self.summary_.update(alpha=self.alpha_, pooled_weight=self.pooled_weight_)
        p, pooled = self._predict_table(self.train_groups_, self.train_context_, out, n_out,
                                        self.alpha_)
        g = self.last_groups_[np.asarray(queries.step)]
        ctx = self._context(np.asarray(queries.target)[:, 0])
        q = np.einsum("nk,nko->no", g, p[:, ctx].transpose(1, 0, 2))
        q = (1 - self.pooled_weight_) * q + self.pooled_weight_ * pooled[ctx]
        return np.log(np.maximum(q, 1e-300))

    def _check_params(self) -> None:
        for name, low in (("n_symbols", 2), ("n_clones", 1), ("n_action_bins", 1),
                          ("local_step", 0), ("n_iter", 1), ("k_max", 2), ("context_bins", 1),
                          ("fit_sample", 2)):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
                raise ValueError(f"CSCG: {name} must be an integer >= {low}, got {value!r}")
        if self.n_contingencies is not None and self.n_contingencies < 1:
            raise ValueError(f"CSCG: n_contingencies must be >= 1, got {self.n_contingencies!r}")
