"""Score a method on a dataset: fit on train, label and predict on test, validate, score, record.

The method runs in a spawned child (:mod:`smcbench.sandbox`) that receives only observation
and query arrays; the truth never leaves this process.  What is scored:

* **contingency recovery** — ARI (and AMI) of the method's test labels against the hidden truth.
  wall: every test step, against the wall position.  objects: the steps whose whole 3x3 patch lies
  on one object or on the background (label: that object, or background); patches straddling an
  edge belong to no single contingency and are excluded (their count is recorded).  retina: the
  contingencies are the saccade-induced shifts, scored as the *visual-field map* accuracy.
* **prediction** — mean negative log-likelihood (nats per query) of the outcomes of counterfactual
  queries, answered either by the method's ``predict_log_proba`` or by the predictor its labels
  imply (:mod:`smcbench.predictor`), and the bits per query gained over the marginal predictor.
* **retina** — the environment-induced predictability: bias-corrected mutual information (bits)
  between field a before and field b after a saccade, averaged over the pairs the method's map
  does not explain as a shift; it must vanish on white noise.
"""
from __future__ import annotations

import datetime as _dt
import shlex
import sys
from concurrent.futures import Executor
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from scipy.special import logsumexp

from .dataset import Dataset
from .methods import MethodSpec, code_hash, code_location, resolve_class, scorer_hash
from .scoring import REFERENCES, _fill, reference_outputs, score
from .records import SCHEMA, seal, write_record
from .sandbox import run_method
from .spec import DatasetSpec, resolve

TRACKS = ("known-k", "unknown-k")
#: tolerance on sum(exp(log_proba)) - 1 per query
NORMALISATION_TOL = 1e-4


class OutputError(ValueError):
    """A method output that breaks the declared format; the message names the rule."""


#: the declared output format, checked by :func:`check_outputs` (OGB-style)
EXPECTED_OUTPUT_FORMAT = {
    "predict(obs)": "numpy.ndarray of integer dtype, shape (len(obs),): one contingency id per "
                    "step; ids are shared between calls (train and test)",
    "predict_log_proba(queries)": "optional; numpy.ndarray of float dtype, shape (len(queries), "
                                  "queries.n_outcomes), finite, each row's logsumexp = 0",
    "summary_": "optional attribute after fit: dict of JSON scalars (k, inflation, ...), recorded",
    "visual_field_map()": "optional, retina only; numpy.ndarray of integer dtype, shape "
                          "(n_saccades, n_fields), entries in [-1, n_fields)",
}


def check_labels(labels: Any, n: int, what: str) -> np.ndarray:
    if not isinstance(labels, np.ndarray):
        raise OutputError(f"{what} must return a numpy.ndarray, got {type(labels).__name__}")
    if labels.dtype.kind not in "iu":
        raise OutputError(f"{what} must return integer labels, got dtype {labels.dtype}")
    if labels.shape != (n,):
        raise OutputError(f"{what} must return shape ({n},), got {labels.shape}")
    return labels.astype(np.int64, copy=False)


def check_log_proba(lp: Any, n: int, k: int) -> np.ndarray:
    what = "predict_log_proba(queries)"
    if not isinstance(lp, np.ndarray):
        raise OutputError(f"{what} must return a numpy.ndarray, got {type(lp).__name__}")
    if lp.dtype.kind != "f":
        raise OutputError(f"{what} must return floats, got dtype {lp.dtype}")
    if lp.shape != (n, k):
        raise OutputError(f"{what} must return shape ({n}, {k}) (queries x outcomes), got {lp.shape}")
    if not np.isfinite(lp).all():
        bad = "NaN" if np.isnan(lp).any() else "infinite values"
        raise OutputError(f"{what} returned {bad}; log-probabilities must be finite")
    err = np.abs(np.expm1(logsumexp(lp.astype(np.float64), axis=1)))
    if (err > NORMALISATION_TOL).any():
        row = int(err.argmax())
        raise OutputError(f"{what}: row {row} sums to {np.exp(logsumexp(lp[row])):.6g}, "
                          f"probabilities must sum to 1")
    return lp.astype(np.float64, copy=False)


def check_map(m: Any, shape: tuple[int, int]) -> np.ndarray:
    what = "visual_field_map()"
    if not isinstance(m, np.ndarray) or m.dtype.kind not in "iu":
        raise OutputError(f"{what} must return an integer numpy.ndarray")
    if m.shape != shape:
        raise OutputError(f"{what} must return shape {shape}, got {m.shape}")
    if m.min() < -1 or m.max() >= shape[1]:
        raise OutputError(f"{what} entries must lie in [-1, {shape[1]})")
    return m.astype(np.int64)


def check_outputs(outputs: dict[str, Any], n_train: int, n_test: int, queries, world) -> dict:
    """Validate everything a method returned; raise :class:`OutputError` naming the rule."""
    out = {"labels_train": check_labels(outputs.get("labels_train"), n_train, "predict(train)"),
           "labels_test": check_labels(outputs.get("labels_test"), n_test, "predict(test)")}
    if "log_proba" in outputs:
        out["log_proba"] = check_log_proba(outputs["log_proba"], len(queries), queries.n_outcomes)
    if "visual_field_map" in outputs:
        out["visual_field_map"] = check_map(outputs["visual_field_map"],
                                            (len(world.commands), world.n_fields))
    if "summary" in outputs:
        out["summary"] = check_summary(outputs["summary"])
    return out


def check_summary(summary: Any) -> dict[str, Any]:
    """A method's ``summary_``: a small dict of JSON scalars (what it chose: k, inflation...)."""
    out = {}
    for key, value in list(summary.items())[:20]:
        if isinstance(value, (np.integer, np.floating, np.bool_)):
            value = value.item()
        if not isinstance(key, str) or not isinstance(value, (int, float, str, bool, type(None))):
            raise OutputError("summary_ must map names to JSON scalars (int, float, str, bool)")
        if isinstance(value, float) and not np.isfinite(value):
            raise OutputError(f"summary_[{key!r}] is not finite")
        out[key[:60]] = value[:200] if isinstance(value, str) else value
    return out


# -- runs --------------------------------------------------------------------------------------
def _versions() -> dict[str, str]:
    from .generate import package_versions
    out = package_versions(("numpy", "scipy", "scikit-learn", "mcap", "igraph", "networkx", "pandas"))
    return {"smcbench": out.pop("smcbench"), "python": sys.version.split()[0], **out}


def _dataset_block(ds: Dataset) -> dict[str, Any]:
    return {"name": ds.spec.name, "version": ds.spec.version, "instance": ds.spec.instance_name,
            "seed": ds.seed, "content_sha256": ds.content_sha256,
            "overrides": ds.spec.overrides, "private_seed": ds.test_seed}


def _base_record(method_block: dict, ds: Dataset, track: str, seed: int, command: str) -> dict:
    return {"schema": SCHEMA, "method": method_block, "dataset": _dataset_block(ds),
            "track": track, "seed": seed,
            "n_contingencies": ds.world.n_contingencies if track == "known-k" else None,
            "versions": _versions(), "command": command,
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d")}


def run_one(method: MethodSpec, ds: Dataset, track: str, seed: int, command: str = "",
            limits: dict | None = None, cache: dict | None = None,
            protect: list[Path] | None = None) -> dict[str, Any]:
    """Evaluate one (method, instance, track, seed); return the sealed record (never raises
    for method faults: they become error records)."""
    cache = {} if cache is None else cache
    ev = dict(ds.spec.evaluation, **(limits or {}))
    k = ds.world.n_contingencies if track == "known-k" else None
    if method.name in REFERENCES:
        block = {"name": method.name, "label": method.name, "params": {}, "reference": True,
                 "code_sha256": scorer_hash(), "code": "smcbench/evaluate.py"}
        rec = _base_record(block, ds, track, seed, command)
        outputs = reference_outputs(method.name, ds, seed)
        rec.update(status="ok", error=None, metrics=_score(ds, outputs, ev["alpha"], cache),
                   timing={"fit_s": 0.0, "predict_s": 0.0, "peak_memory_mb": None})
        return seal(rec)
    cls = resolve_class(method.name)
    block = {"name": method.name, "label": method.label, "params": method.params,
             "reference": False, "code_sha256": code_hash(cls), "code": code_location(cls)}
    rec = _base_record(block, ds, track, seed, command)
    _fill(ds, cache)
    inputs = {"train": cache["train_obs"], "test": cache["test_obs"], "queries": cache["queries"],
              "world": ds.world.name}
    from .generate import data_dir
    hide = [str(data_dir())] + ([str(ds.path)] if ds.path else [])
    outcome = run_method(method.name, method.params, seed, k, inputs,
                         float(ev["time_limit_s"]), int(ev["memory_limit_mb"]), hide=hide,
                         readonly=[str(p) for p in protect or []], threads=int(ev["threads"]))
    timing = {"fit_s": outcome.timings.get("fit_s"), "predict_s": outcome.timings.get("predict_s"),
              "fit_cpu_s": outcome.timings.get("fit_cpu_s"),
              "peak_memory_mb": None if np.isnan(outcome.peak_memory_mb) else outcome.peak_memory_mb}
    if outcome.ok:
        try:
            checked = check_outputs(outcome.outputs, len(cache["train_obs"]), len(cache["test_obs"]),
                                    cache["queries"], ds.world)
        except OutputError as exc:
            outcome.ok, outcome.stage, outcome.error = False, "validate", str(exc)
    if not outcome.ok:
        rec.update(status="error", metrics={}, timing=timing,
                   error={"stage": outcome.stage, "message": f"method {method.name!r}: "
                          f"{outcome.error}", "log_tail": outcome.log_tail[-500:]})
        return seal(rec)
    rec["isolation"] = outcome.isolation
    rec.update(status="ok", error=None, timing=timing, summary=checked.get("summary", {}),
               metrics=_score(ds, checked, ev["alpha"], cache))
    return seal(rec)


def _score(ds: Dataset, outputs: dict, alpha: float, cache: dict) -> dict:
    """Score with one BLAS/OpenMP thread: the same sums, hence metrics, on any setting."""
    from threadpoolctl import threadpool_limits
    with threadpool_limits(1):
        return score(ds, outputs, alpha, cache)


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,2,5"`` -> [0, 2, 5]."""
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part.strip()[1:]:
                lo, hi = part.split("-", 1)
                out.extend(range(int(lo), int(hi) + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected N, N-M or a comma list") from None
    if not out or min(out) < 0:
        raise ValueError(f"--seeds {text!r}: seeds must be non-negative")
    return sorted(set(out))


def evaluate(method: str | MethodSpec,
             dataset: str | DatasetSpec | Sequence[str | DatasetSpec], seeds: Iterable[int] = (0,),
             tracks: Sequence[str] = TRACKS, results: Path | None = None,
             overrides: dict | None = None, private_seed: bool = False, limits: dict | None = None,
             command: str | None = None,
             progress: Callable[[str], None] | None = None, jobs: int = 1,
             executor: str | Executor = "process",
             scheduler: str | None = None) -> list[dict[str, Any]]:
    """Evaluate a method on every seed and track of a dataset (or of several datasets); write
    and return the records, in (dataset, seed, track) order.

    The runs are independent tasks (:func:`smcbench.executors.run_task`) run by ``executor``:
    ``"process"`` (``jobs`` local processes; one job runs in this process), ``"thread"``, ``"dask"``
    (the workers of the cluster whose scheduler is at ``scheduler``), or an ``Executor`` given
    as is.  Each worker generates the instances it needs; each record comes back here and is
    written once.  ``private_seed=True`` simulates the whole instance in memory from fresh random
    seeds and never writes it to disk; the seeds are recorded once the predictions are in.
    """
    from .executors import make_executor, method_code_hash
    say = progress or (lambda msg: None)
    mspec = method if isinstance(method, MethodSpec) else MethodSpec(method)
    # fail early, in this process, on a bad name; the workers must find the same code
    code = method_code_hash(mspec.name)
    items = list(dataset) if isinstance(dataset, (list, tuple)) else [dataset]
    specs = [d if isinstance(d, DatasetSpec) else resolve(d, overrides) for d in items]
    for t in tracks:
        if t not in TRACKS:
            raise ValueError(f"unknown track {t!r} (known: {', '.join(TRACKS)})")
    command = command if command is not None else shlex.join(["smcbench", *sys.argv[1:]])
    pool = executor if isinstance(executor, Executor) else make_executor(executor, jobs, scheduler)
    try:
        return _evaluate_on(pool, mspec, code, specs, list(seeds), list(tracks), results,
                            private_seed, limits, command, say)
    finally:
        if pool is not executor:
            pool.shutdown(wait=True, cancel_futures=True)


def _evaluate_on(pool, mspec: MethodSpec, code: str, specs: list[DatasetSpec], seeds: list[int],
                 tracks: list[str], results: Path | None, private_seed: bool,
                 limits: dict | None, command: str, say: Callable[[str], None]) -> list[dict]:
    """:func:`evaluate`'s submitting side: prepare the instances, run, write as records come."""
    import secrets
    from . import executors as ex
    instances = [(spec, seed) for spec in specs for seed in seeds]
    content: list[str | None] = [None] * len(instances)
    private: list[dict | None] = [None] * len(instances)
    if private_seed:
        private = [{"instance_seed": secrets.randbits(63), "test_seed": secrets.randbits(63)}
                   for _ in instances]
    else:  # generated where they are used; the hash each task must find is the first one's
        for i, info, exc in ex.completed(pool, ex.prepare_instance,
                                         [ex.instance_task(s, seed) for s, seed in instances]):
            if exc is not None:
                raise exc
            content[i] = info["content_sha256"]
    protect = []
    if results is not None:          # made now, so that it is read-only for the first methods too
        Path(results).mkdir(parents=True, exist_ok=True)
        protect = [str(Path(results).resolve())]
    tasks = [ex.run_description(mspec, spec, seed, track, code_sha256=code,
                                content_sha256=content[i], command=command, limits=limits,
                                protect=protect, private=private[i])
             for i, (spec, seed) in enumerate(instances) for track in tracks]
    out: list[dict | None] = [None] * len(tasks)
    for i, rec, exc in ex.completed(pool, ex.run_task, tasks):
        if exc is not None:
            rec = ex.failure_record(tasks[i], ex.one_line(exc))
        if results is not None:
            write_record(Path(results), rec)
        t = tasks[i]
        say(f"{t['spec']['name']} seed {t['seed']} {t['track']}: {mspec.label}")
        if rec["status"] != "ok":
            say(f"  error: {rec['error']['message']}")
        out[i] = rec
    return out


def load_spec(spec: DatasetSpec, seed: int) -> Dataset:
    """Load (generating if needed) the public instance of a resolved spec."""
    from .dataset import open_folder
    from .generate import generate, instance_dir
    folder = instance_dir(spec, seed)
    generate(spec, seed, out=folder)
    return open_folder(folder)


__all__ = ["evaluate", "run_one", "score", "check_outputs", "EXPECTED_OUTPUT_FORMAT", "TRACKS",
           "REFERENCES", "OutputError", "parse_seeds", "resolve_class"]
