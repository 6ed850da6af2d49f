"""Scoring: the metrics of one run's validated outputs on one instance.

Pure functions of an :class:`~smcbench.evaluation.instance.Instance` (truth included) and a
method's checked outputs.  What is scored:

* **contingency recovery** — ARI (and AMI) of the method's test labels against the hidden truth,
  on the steps the world scores (:meth:`World.scored_steps`: for example the objects world
  excludes patches straddling an edge, and records how many), and whatever the world adds on
  those steps (:meth:`World.recovery_metrics`: the objects world's class-balanced score);
* **prediction** — mean negative log-likelihood (nats per query) of the outcomes of
  counterfactual queries, answered by the method's ``predict_log_proba`` or by the predictor its
  outputs imply (:meth:`World.implied_log_proba`), and the bits per query gained over the
  marginal predictor (the same model with one contingency);
* whatever else the world measures (:meth:`World.extra_metrics`: the retina's visual-field map
  accuracy and the environment-induced predictability it leaves).

This module is part of every record's code hash: changing it invalidates stored results.
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .. import metrics
from .instance import Instance


def score(inst: Instance, outputs: Mapping[str, Any], alpha: float | str,
          with_ami: bool = True) -> dict[str, Any]:
    """All metrics of one run's validated outputs.

    ``alpha`` smooths the implied predictors: a number, or ``"heldout"`` to choose it per model
    (the method's and the marginal's, each on held-out train samples), reported as ``alpha``
    and ``marginal_alpha``.  Sums run on one BLAS/OpenMP thread, so any thread setting gives
    the same metrics.  ``with_ami`` False leaves AMI out (None): its expected-MI term is the
    slowest recovery metric, and a caller that only ranks outputs by other metrics (the
    envelope of the static candidates) does not need it; every record has it.
    """
    from threadpoolctl import threadpool_limits
    with threadpool_limits(1):
        return _score(inst, outputs, alpha, with_ami)


def _score(inst: Instance, outputs: Mapping[str, Any], alpha: float | str,
           with_ami: bool = True) -> dict[str, Any]:
    world, queries = inst.world, inst.queries
    m: dict[str, Any] = {"n_queries": int(len(queries)),
                         "n_labels": int(np.unique(outputs["labels_test"]).size)}
    scored = inst.scored
    if scored.mask is not None:
        lab = np.asarray(outputs["labels_test"])[scored.mask]
        m.update(ari=metrics.ari(scored.labels, lab),
                 ami=metrics.ami(scored.labels, lab) if with_ami else None,
                 n_scored=int(scored.mask.sum()), n_excluded=scored.excluded)
        m.update(world.recovery_metrics(scored.labels, lab))
    else:
        m.update(ari=None, ami=None, n_scored=0, n_excluded=0)
    train, test = inst.view
    m.update(world.extra_metrics(train, test, queries, outputs))
    marginal_ll, marginal_alpha, marginal_lp = inst.marginal_queries(alpha)
    if "log_proba" in outputs:
        # a method's own answers, or a reference row's given distribution (``@simulator``)
        lp = np.asarray(outputs["log_proba"])[np.arange(len(queries)), inst.answers]
        m["predictor"] = str(outputs.get("predictor", "method"))
    else:
        info: dict = {}
        lp = world.implied_log_proba(train, test, outputs, queries, inst.answers, alpha, info)
        m["predictor"] = f"implied by {world.implied_by}"
        m["alpha"] = info["alpha"]
    ll = metrics.mean_log_likelihood(lp)
    m["nll_nats"] = -ll
    m["marginal_nll_nats"] = -marginal_ll
    m["marginal_alpha"] = marginal_alpha
    m["bits_gained"] = metrics.bits_gained(ll, marginal_ll)
    m.update(world.prediction_metrics(queries, np.asarray(lp, np.float64), marginal_lp))
    return m
