"""Score a method on a dataset: fit on train, label and predict on test, validate, score, record.

The method runs confined (:mod:`smcbench.evaluation.sandbox`): it receives only observation and
query arrays, replies in a declared format read without code, and cannot reach this process,
the truth, the network or any file outside its scratch.  What is scored:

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
import json
import shlex
import sys
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from .dataset import Dataset
from .evaluation import confinement
from .evaluation.outputs import (EXPECTED_OUTPUT_FORMAT, Expected, OutputError, check_outputs,
                                 parse_reply)
from .evaluation import sandbox
from .evaluation.sandbox import Limits, run_method
from .evaluation.wire import WireError
from .methods import MethodError, MethodSpec, MethodSource, locate, scorer_hash
from .scoring import REFERENCES, _fill, reference_outputs, score
from .records import SCHEMA, seal, write_record
from .spec import DatasetSpec, resolve

TRACKS = ("known-k", "unknown-k")
#: default process (and thread) count of a method's whole tree, where the spec sets none
MAX_PROCESSES = 256


def versions() -> dict[str, str]:
    """The versions a record carries: smcbench, Python, and the libraries that shape scores."""
    from .versions import package_versions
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
            "versions": versions(), "command": command,
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d")}


def expected_outputs(ds: Dataset, cache: dict) -> Expected:
    """The shapes this instance admits in a method's reply."""
    world = ds.world
    shape = (len(world.commands), world.n_fields) if world.name == "retina" else None
    return Expected(len(cache["train_obs"]), len(cache["test_obs"]), len(cache["queries"]),
                    cache["queries"].n_outcomes, shape)


def job_message(method: MethodSpec, source: MethodSource, seed: int, k: int | None,
                cache: dict, want_map: bool) -> tuple[dict, dict]:
    """The job a method's process receives: observation and query arrays, nothing else."""
    try:
        json.dumps(method.params, allow_nan=False)
    except (TypeError, ValueError):
        raise MethodError(f"method {method.name!r}: hyper-parameters must be JSON values") from None
    train, test, queries = cache["train_obs"], cache["test_obs"], cache["queries"]
    arrays = {}
    for split, obs in (("train", train), ("test", test)):
        for c in ("t", "episode", "motor", "command", "sensor"):
            arrays[f"{split}.{c}"] = getattr(obs, c)
    arrays["queries.step"], arrays["queries.target"] = queries.step, queries.target
    for name, value in queries.alphabet.items():
        arrays[f"queries.alphabet.{name}"] = value
    job = {"name": method.name, "target": source.target, "params": method.params, "seed": seed,
           "keep": [str(source.path.parent)],
           "n_contingencies": k, "description": train.description, "want_map": want_map,
           "queries": {"n_outcomes": int(queries.n_outcomes), "alphabet": sorted(queries.alphabet)}}
    return job, arrays


def hidden_folders(ds: Dataset, extra: Sequence[str] = ()) -> list[str]:
    """Folders a method must not see: the data folders, and where keys are kept."""
    from .storage import data_dir
    home = Path.home()
    out = [data_dir(), home / ".config" / "smcbench", home / ".ssh", home / ".gnupg", *extra]
    if ds.path is not None:
        out.append(ds.path)
    return [str(Path(p).resolve()) for p in out]


@dataclass
class Ran:
    """A method's run, not yet scored: what came back from its sandbox (no truth read yet)."""

    method: MethodSpec
    block: dict[str, Any]
    expected: Expected | None
    outcome: Any = None
    outputs: dict[str, Any] | None = None


def run_one(method: MethodSpec, ds: Dataset, track: str, seed: int, command: str = "",
            limits: dict | None = None, cache: dict | None = None, *,
            require_full: bool = False, hide: Sequence[str] = ()) -> dict[str, Any]:
    """Evaluate one (method, instance, track, seed); return the sealed record (never raises
    for method faults: they become error records): :func:`run_method_on` then :func:`conclude`.
    """
    cache = {} if cache is None else cache
    ran = run_method_on(method, ds, track, seed, limits, cache, require_full=require_full,
                        hide=hide)
    return conclude(ran, ds, track, seed, command, limits, cache)


def run_method_on(method: MethodSpec, ds: Dataset, track: str, seed: int,
                  limits: dict | None, cache: dict, *, require_full: bool = False,
                  hide: Sequence[str] = ()) -> Ran:
    """Run the method on the instance's observations; read no truth.

    The method's files are hashed, never imported here; its process runs confined
    (:mod:`smcbench.evaluation.sandbox`); its reply is bytes in the declared format, bounded
    before it is read.  ``require_full`` refuses to run unless full confinement is observed.
    """
    if method.name in REFERENCES:
        block = {"name": method.name, "label": method.name, "params": {}, "reference": True,
                 "code_sha256": scorer_hash(), "code": "smcbench/evaluate.py"}
        return Ran(method, block, None)
    ev = dict(ds.spec.evaluation, **(limits or {}))
    k = ds.world.n_contingencies if track == "known-k" else None
    source = locate(method.name)
    block = {"name": method.name, "label": method.label, "params": method.params,
             "reference": False, "code_sha256": source.code_sha256, "code": source.location}
    _fill(ds, cache)
    expected = expected_outputs(ds, cache)
    job, arrays = job_message(method, source, seed, k, cache, expected.map_shape is not None)
    run_limits = Limits(time_s=float(ev["time_limit_s"]), memory_mb=int(ev["memory_limit_mb"]),
                        cpu_s=float(ev["cpu_limit_s"]) if ev.get("cpu_limit_s") else None,
                        processes=int(ev.get("max_processes") or MAX_PROCESSES),
                        threads=int(ev["threads"]))
    outcome = run_method(job, arrays, run_limits, hide=hidden_folders(ds, hide),
                         max_reply_bytes=expected.max_reply_bytes(), require_full=require_full)
    return Ran(method, block, expected, outcome)


def conclude(ran: Ran, ds: Dataset, track: str, seed: int, command: str, limits: dict | None,
             cache: dict) -> dict[str, Any]:
    """Check the reply and score it against the truth (read now, once the method is done)."""
    ev = dict(ds.spec.evaluation, **(limits or {}))
    rec = _base_record(ran.block, ds, track, seed, command)
    if ran.expected is None:                                 # a reference row
        outputs = reference_outputs(ran.method.name, ds, seed)
        rec.update(status="ok", error=None, metrics=_score(ds, outputs, ev["alpha"], cache),
                   timing={"fit_s": 0.0, "predict_s": 0.0, "peak_memory_mb": None})
        return seal(rec)
    outcome, expected = ran.outcome, ran.expected
    timing = {"wall_s": outcome.wall_s, "cpu_s": outcome.cpu_s,
              "peak_memory_mb": outcome.peak_memory_mb}
    rec["isolation"] = outcome.isolation
    stage, error, tb, checked = outcome.stage, outcome.error, "", None
    if outcome.ok:
        try:
            reply = parse_reply(outcome.reply, expected)
            if reply["ok"]:
                timing.update(reply["timings"])
                checked = check_outputs(reply, expected)
            else:
                stage, error, tb = reply["stage"], reply["error"], reply["traceback"]
        except OutputError as exc:
            stage, error = "validate", str(exc)
        except WireError as exc:
            stage, error = "reply", f"sent a malformed reply ({exc})"
    if checked is None:
        rec.update(status="error", metrics={}, timing=timing,
                   error={"stage": stage, "message": f"method {ran.method.name!r}: {error}",
                          "log_tail": outcome.log_tail[-1000:], "traceback": tb})
        return seal(rec)
    rec.update(status="ok", error=None, timing=timing, summary=checked.get("summary", {}),
               metrics=_score(ds, checked, ev["alpha"], cache))
    return seal(rec)


def _score(ds: Dataset, outputs: dict, alpha: float, cache: dict) -> dict:
    """Score with one BLAS/OpenMP thread: the same sums, hence metrics, on any setting."""
    from threadpoolctl import threadpool_limits
    with threadpool_limits(1):
        return score(ds, outputs, alpha, cache)


def run_line(rec: dict[str, Any]) -> str:
    """One line saying what a record is and how it ended: its headline score, or its failure."""
    head = f"{rec['dataset']['name']} seed {rec['seed']} {rec['track']} {rec['method']['label']}"
    if rec["status"] != "ok":
        return f"{head}: failed at {rec['error']['stage']} (see the error below)"
    m, t = rec["metrics"], rec.get("timing") or {}
    score = (f"ARI {m['ari']:.3f}" if m.get("ari") is not None else
             f"VF {m['visual_field_accuracy']:.3f}" if m.get("visual_field_accuracy") is not None
             else "no headline score")
    took = t.get("wall_s") if t.get("wall_s") is not None else t.get("fit_s")
    return f"{head}: {score}, {m['bits_gained']:+.2f} bits" + (f", {took:.1f} s" if took else "")


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,2,5"`` -> [0, 2, 5]."""
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part.strip()[1:]:
                lo, hi = part.split("-", 1)
                if int(hi) < int(lo):
                    raise OverflowError
                out.extend(range(int(lo), int(hi) + 1))
            else:
                out.append(int(part))
    except OverflowError:
        raise ValueError(f"--seeds {text!r}: a range N-M must have N <= M") from None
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
             scheduler: str | None = None, sign_key: str | Path | None = None) -> list[dict[str, Any]]:
    """Evaluate a method on every seed and track of a dataset (or of several datasets); write
    and return the records, in (dataset, seed, track) order.

    The runs are independent tasks (:func:`smcbench.executors.run_task`) run by ``executor``:
    ``"process"`` (``jobs`` local processes; one job runs in this process), ``"thread"``, ``"dask"``
    (the workers of the cluster whose scheduler is at ``scheduler``), or an ``Executor`` given
    as is.  Each worker generates the instances it needs; each record comes back here and is
    written once.  ``private_seed=True`` has each worker draw fresh seeds, simulate the instance
    in memory and run the method fully confined (refused, with
    :class:`~smcbench.evaluation.confinement.ConfinementError`, where that is impossible);
    ``sign_key`` signs each record here, as it comes back, with a maintainer's key.
    """
    from .executors import make_executor, method_code_hash, stop as ex_stop
    confinement.protect_self()
    say = progress or (lambda msg: None)
    mspec = method if isinstance(method, MethodSpec) else MethodSpec(method)
    # fail early, in this process, on a bad name; the workers must find the same code
    code = method_code_hash(mspec.name)
    items = list(dataset) if isinstance(dataset, (list, tuple)) else [dataset]
    specs = [d if isinstance(d, DatasetSpec) else resolve(d, overrides) for d in items]
    for t in tracks:
        if t not in TRACKS:
            raise ValueError(f"unknown track {t!r} (known: {', '.join(TRACKS)})")
    key = None
    if sign_key is not None:
        from .signing import load_private_key
        key = load_private_key(Path(sign_key))
    if private_seed and executor != "dask" and mspec.name not in REFERENCES:
        lacking = confinement.probe()
        if lacking:
            raise confinement.ConfinementError(
                f"--private-seed needs full confinement of the method, missing here: {lacking[0]}")
    command = command if command is not None else shlex.join(["smcbench", *sys.argv[1:]])
    confinement.remove_stale_cgroups()
    pool = executor if isinstance(executor, Executor) else make_executor(executor, jobs, scheduler)
    hide = [str(Path(sign_key).expanduser().resolve().parent)] if sign_key is not None else []
    sandbox.resume()
    try:
        return _evaluate_on(pool, mspec, code, specs, list(seeds), list(tracks), results,
                            private_seed, limits, command, say, key, hide)
    except KeyboardInterrupt:
        ex_stop(pool)             # the runs in progress end now, their methods' trees killed
        raise
    finally:
        if pool is not executor:
            pool.shutdown(wait=True, cancel_futures=True)


def _evaluate_on(pool, mspec: MethodSpec, code: str, specs: list[DatasetSpec], seeds: list[int],
                 tracks: list[str], results: Path | None, private_seed: bool,
                 limits: dict | None, command: str, say: Callable[[str], None], key,
                 hide: list[str]) -> list[dict]:
    """:func:`evaluate`'s submitting side: prepare the instances, run, write as records come."""
    from . import executors as ex
    from .files import remove_stale_temporaries
    instances = [(spec, seed) for spec in specs for seed in seeds]
    content: list[str | None] = [None] * len(instances)
    if not private_seed:   # generated where they are used; the hash each task must find is the first one's
        for i, info, exc in ex.completed(pool, ex.prepare_instance,
                                         [ex.instance_task(s, seed) for s, seed in instances]):
            if exc is not None:
                raise exc
            content[i] = info["content_sha256"]
    if results is not None:
        Path(results).mkdir(parents=True, exist_ok=True)
        for folder in [Path(results), *Path(results).iterdir()]:
            if folder.is_dir():
                remove_stale_temporaries(folder)
    # private: one task per instance (its seeds are drawn by the worker, shared by its tracks)
    groups = [tracks] if private_seed else [[t] for t in tracks]
    tasks = [ex.run_description(mspec, spec, seed, group, code_sha256=code,
                                content_sha256=content[i], command=command, limits=limits,
                                private=private_seed, hide=hide)
             for i, (spec, seed) in enumerate(instances) for group in groups]
    out: list[list[dict] | None] = [None] * len(tasks)
    done, total = 0, len(instances) * len(tracks)
    say(f"running {mspec.label}: {total} run(s) on {ex.executor_label(pool)}")
    for i, recs, exc in ex.completed(pool, ex.run_task, tasks):
        if exc is not None:
            recs = ex.failure_records(tasks[i], ex.one_line(exc))
        if key is not None:
            from .signing import sign_record
            recs = [sign_record(r, key) for r in recs]
        for rec in recs:
            if results is not None:
                write_record(Path(results), rec)
            done += 1
            say(f"[{done}/{total}] finished {run_line(rec)}")
        out[i] = recs
    return [r for recs in out for r in recs or []]


def load_spec(spec: DatasetSpec, seed: int) -> Dataset:
    """Load (generating if needed) the public instance of a resolved spec."""
    from .dataset import open_folder
    from .generate import generate
    from .storage import instance_dir
    folder = instance_dir(spec, seed)
    generate(spec, seed, out=folder)
    return open_folder(folder)


__all__ = ["evaluate", "run_one", "score", "check_outputs", "EXPECTED_OUTPUT_FORMAT", "TRACKS",
           "REFERENCES", "OutputError", "parse_seeds"]
