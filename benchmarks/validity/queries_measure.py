"""Query design v2 (probe episodes): bits gained by the reference rows, spectral and look-ups.

    python benchmarks/validity/queries_measure.py DATASET SEED...   (writes results/queries/)

Per dataset and seed: bits gained over the marginal by ``@marginal``, ``@truth``,
``@simulator`` (when the installed package has it), the paper's spectral pipeline, labels that
are a function of the sensor (wall: 15 sensor quantiles), and the look-ups of the destination in
the test observations (``tests/lookups.py``: exact, nearest, rebuilt), each scored at its best
mixing weight against the marginal.  On the wall also the *cross-episode* look-up: identify the
wall from the probe's readings by their nearest train readings and answer from the matched
train episodes at the target angle: a nonparametric model of the contingency, not a leak.
Run it with ``PYTHONPATH`` pointing at an older checkout to measure the old query design.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
import lookups  # noqa: E402
from smcbench.dataset import in_memory  # noqa: E402
from smcbench.evaluation.instance import Instance  # noqa: E402
from smcbench.evaluation.references import REFERENCES, reference_outputs  # noqa: E402
from smcbench.evaluation.scoring import score  # noqa: E402
from smcbench.spec import resolve  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "queries"


def cross_episode_wall(world, train, test, queries, window: int = 50) -> np.ndarray:
    """Per query, the outcome-bin distribution voted by the probe's steps: each probe step's
    nearest train reading (motor, sensor) names a train step; the reading nearest the target
    angle within ``window`` steps of it, in its episode, casts one vote."""
    from scipy.spatial import cKDTree
    scale = np.array([1.0, 1.0])
    tree = cKDTree(np.column_stack([train.motor.reshape(-1), train.sensor.reshape(-1)]) * scale)
    win = lookups.episode_windows(test.episode, queries.step)       # the probe's steps
    steps = np.unique(win[win >= 0])
    _, match = tree.query(np.column_stack([test.motor[steps, 0], test.sensor[steps, 0]]) * scale)
    match_of = np.full(len(test.episode), -1)
    match_of[steps] = match
    n_out = queries.n_outcomes
    votes = np.zeros((len(queries), n_out))
    t_motor, t_bin = train.motor.reshape(-1), world.outcome_bin(train.sensor.reshape(-1))
    offs = np.arange(-window, window + 1)
    for col in range(win.shape[1]):                 # one probe step of every query at a time
        m = np.where(win[:, col] >= 0, match_of[np.maximum(win[:, col], 0)], -1)
        cand = np.clip(m[:, None] + offs[None, :], 0, len(t_motor) - 1)
        same = (train.episode[cand] == train.episode[np.maximum(m, 0)][:, None]) & (m[:, None] >= 0)
        gap = np.where(same, np.abs(t_motor[cand] - queries.target.reshape(-1, 1)), np.inf)
        best = cand[np.arange(len(cand)), gap.argmin(axis=1)]
        ok = np.isfinite(gap.min(axis=1))
        votes[np.nonzero(ok)[0], t_bin[best[ok]]] += 1
    return votes


def mixture_bits(dist: np.ndarray, answers: np.ndarray, marginal_lp: np.ndarray) -> float:
    """Bits gained by a distribution per query mixed with the marginal at the best weight."""
    p = dist[np.arange(len(answers)), answers]
    return max(float(np.mean(np.log((1 - e) * p + e * np.exp(marginal_lp)) - marginal_lp)
                     / np.log(2)) for e in lookups.EPSILONS)


def run(name: str, seed: int) -> dict:
    spec = resolve(name)
    inst = Instance(in_memory(spec, seed))
    world, queries, answers = inst.world, inst.queries, inst.answers
    train, test = inst.view
    alpha = spec.evaluation["alpha"]
    rows: dict[str, float] = {}
    for ref in ("@marginal", "@truth", "@simulator"):
        if ref in REFERENCES:
            rows[ref] = score(inst, reference_outputs(ref, inst, seed), alpha)["bits_gained"]
    t0 = time.time()
    from smcbench.baselines.spectral import Spectral
    m = Spectral(seed=seed, n_contingencies=world.n_contingencies).fit(inst.train)
    out = {"labels_train": m.predict(inst.train), "labels_test": m.predict(inst.test)}
    if world.map_shape is not None:
        out["visual_field_map"] = m.visual_field_map()
    rows["spectral"] = score(inst, out, alpha)["bits_gained"]
    spectral_s = time.time() - t0
    marginal_lp = world.implied_log_proba(
        train, test, world.structure_free_outputs(len(train), len(test)), queries, answers, alpha)
    hits: dict[str, float] = {}
    if world.name == "wall":
        edges = np.quantile(inst.train.sensor[:, 0], np.linspace(0, 1, world.n_walls + 1)[1:-1])
        quant = {"labels_train": np.searchsorted(edges, inst.train.sensor[:, 0]),
                 "labels_test": np.searchsorted(edges, inst.test.sensor[:, 0])}
        sq = score(inst, quant, alpha)
        rows["sensor-quantiles"], rows["sensor-quantiles alpha"] = sq["bits_gained"], sq["alpha"]
    if "@simulator" not in REFERENCES and world.name == "wall":
        return {"dataset": name, "seed": seed, "bits": rows, "hit_rate": hits,   # too long
                "n_queries": len(queries), "spectral_s": round(spectral_s, 1)}   # episodes
    for kind, (ans, found) in lookups.LOOKUPS[world.name](world, test, queries).items():
        rows[f"lookup-{kind}"], hits[kind] = lookups.lookup_bits(ans, found, answers, marginal_lp)
    if world.name == "wall":
        votes = cross_episode_wall(world, train, test, queries)
        dist = (votes + 0.1) / (votes + 0.1).sum(axis=1, keepdims=True)
        rows["lookup-cross-episode"] = mixture_bits(dist, answers, marginal_lp)
        rows["lookup-cross-episode argmax right"] = float(np.mean(votes.argmax(axis=1) == answers))
    return {"dataset": name, "seed": seed, "bits": rows, "hit_rate": hits,
            "n_queries": len(queries), "spectral_s": round(spectral_s, 1)}


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    tag = "v2" if "@simulator" in REFERENCES else "v1"
    for s in sys.argv[2:]:
        res = run(sys.argv[1], int(s))
        print(json.dumps(res), flush=True)
        (OUT / f"{sys.argv[1]}_{tag}_s{s}.json").write_text(json.dumps(res, indent=1))
