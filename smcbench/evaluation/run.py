"""One run: one method on one instance, seed and track — run confined, then scored, as a record.

:func:`run_method_on` builds the method's job from the instance's observations and queries
only, runs it in its sandbox (:mod:`smcbench.evaluation.sandbox`) and keeps the reply unread;
:func:`conclude` checks the reply in the declared format and scores it against the truth, read
only now.  Both ends of a run, and the failures of runs that never came back
(:func:`failure_record`), share one record skeleton (:func:`skeleton`).
"""
from __future__ import annotations

import datetime as _dt
import functools
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ..dataset import Dataset
from ..methods import MethodError, MethodSource, MethodSpec, locate, scorer_hash
from ..records import SCHEMA, seal
from .instance import Instance
from .outputs import Expected, OutputError, check_outputs, check_summary, parse_reply
from ..shortcuts import SHORTCUTS
from .references import REFERENCES, reference_outputs
from .sandbox import Limits, run_method
from .scoring import score
from .wire import WireError

TRACKS = ("known-k", "unknown-k")
#: default process (and thread) count of a method's whole tree, where the spec sets none
MAX_PROCESSES = 256


def versions() -> dict[str, str]:
    """The versions a record carries: smcbench, Python, and the libraries that shape scores."""
    return dict(_versions())


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:
    # read once per process: the libraries this process imported cannot change under it
    from ..versions import package_versions
    out = package_versions(("numpy", "scipy", "scikit-learn", "mcap", "igraph", "networkx", "pandas"))
    return {"smcbench": out.pop("smcbench"), "python": sys.version.split()[0], **out}


def dataset_block(ds: Dataset) -> dict[str, Any]:
    """What a record says of the instance it was made on."""
    return {"name": ds.spec.name, "version": ds.spec.version, "instance": ds.spec.instance_name,
            "seed": ds.seed, "content_sha256": ds.content_sha256,
            "overrides": ds.spec.overrides, "private_seed": ds.test_seed}


def reference_block(name: str) -> dict[str, Any]:
    """What a record says of a reference row: the evaluator's own code made it."""
    return {"name": name, "label": name, "params": {}, "reference": True,
            "code_sha256": scorer_hash(), "code": "smcbench/evaluate.py"}


def skeleton(method: dict[str, Any], dataset: dict[str, Any], track: str, seed: int,
             n_contingencies: int, command: str) -> dict[str, Any]:
    """The fields every record has, before its outcome (status, metrics, timing, error)."""
    return {"schema": SCHEMA, "method": method, "dataset": dataset, "track": track, "seed": seed,
            "n_contingencies": n_contingencies if track == "known-k" else None,
            "versions": versions(), "command": command,
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d")}


def failure_record(base: dict[str, Any], stage: str, message: str, *, timing: dict | None = None,
                   log_tail: str = "", traceback: str = "") -> dict[str, Any]:
    """The sealed error record of a run that failed at ``stage``."""
    return seal(dict(base, status="error", metrics={}, timing=timing or {},
                     error={"stage": stage, "message": message, "log_tail": log_tail[-1000:],
                            "traceback": traceback}))


def job_message(method: MethodSpec, source: MethodSource, seed: int, k: int | None,
                inst: Instance) -> tuple[dict, dict]:
    """The job a method's process receives: observation and query arrays, nothing else."""
    try:
        json.dumps(method.params, allow_nan=False)
    except (TypeError, ValueError):
        raise MethodError(f"method {method.name!r}: hyper-parameters must be JSON values") from None
    queries = inst.queries
    arrays = {}
    for split, obs in (("train", inst.train), ("test", inst.test)):
        for c in ("t", "episode", "motor", "command", "sensor"):
            arrays[f"{split}.{c}"] = getattr(obs, c)
    arrays["queries.step"], arrays["queries.target"] = queries.step, queries.target
    for name, value in queries.alphabet.items():
        arrays[f"queries.alphabet.{name}"] = value
    job = {"name": method.name, "target": source.target, "params": method.params, "seed": seed,
           "keep": [str(source.path.parent)],
           "n_contingencies": k, "description": inst.train.description,
           "want_map": inst.world.map_shape is not None,
           "want_pixel_map": inst.world.pixel_map_shape is not None,
           "queries": {"n_outcomes": int(queries.n_outcomes), "alphabet": sorted(queries.alphabet)}}
    return job, arrays


def hidden_folders(ds: Dataset, extra: Sequence[str] = ()) -> list[str]:
    """Folders a method must not see: the data folders, and where keys are kept."""
    from ..storage import data_dir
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
    #: seconds of the whole sandboxed run, start and teardown included (the profile's stage)
    sandbox_s: float | None = None


def run_one(method: MethodSpec, inst: Instance | Dataset, track: str, seed: int,
            command: str = "", limits: dict | None = None, *, require_full: bool = False,
            hide: Sequence[str] = ()) -> dict[str, Any]:
    """Evaluate one (method, instance, track, seed); return the sealed record (never raises
    for method faults: they become error records): :func:`run_method_on` then :func:`conclude`.
    """
    inst = inst if isinstance(inst, Instance) else Instance(inst)
    ran = run_method_on(method, inst, track, seed, limits, require_full=require_full, hide=hide)
    return conclude(ran, inst, track, seed, command, limits)


def _evaluation(inst: Instance, limits: dict | None) -> dict[str, Any]:
    return dict(inst.dataset.spec.evaluation, **(limits or {}))


def run_method_on(method: MethodSpec, inst: Instance, track: str, seed: int,
                  limits: dict | None, *, require_full: bool = False,
                  hide: Sequence[str] = ()) -> Ran:
    """Run the method on the instance's observations; read no truth.

    The method's files are hashed, never imported here; its process runs confined
    (:mod:`smcbench.evaluation.sandbox`); its reply is bytes in the declared format, bounded
    before it is read.  ``require_full`` refuses to run unless full confinement is observed.
    """
    if method.name in REFERENCES:
        return Ran(method, reference_block(method.name), None)
    ev = _evaluation(inst, limits)
    k = inst.world.n_contingencies if track == "known-k" else None
    source = locate(method.name)
    block = {"name": method.name, "label": method.label, "params": method.params,
             "reference": False, "code_sha256": source.code_sha256, "code": source.location}
    expected = inst.expected
    job, arrays = job_message(method, source, seed, k, inst)
    run_limits = Limits(time_s=float(ev["time_limit_s"]), memory_mb=int(ev["memory_limit_mb"]),
                        cpu_s=float(ev["cpu_limit_s"]) if ev.get("cpu_limit_s") else None,
                        processes=int(ev.get("max_processes") or MAX_PROCESSES),
                        threads=int(ev["threads"]))
    t0 = time.perf_counter()
    outcome = run_method(job, arrays, run_limits, hide=hidden_folders(inst.dataset, hide),
                         max_reply_bytes=expected.max_reply_bytes(), require_full=require_full)
    return Ran(method, block, expected, outcome, sandbox_s=time.perf_counter() - t0)


def conclude(ran: Ran, inst: Instance, track: str, seed: int, command: str,
             limits: dict | None) -> dict[str, Any]:
    """Check the reply and score it against the truth (read now, once the method is done)."""
    t0 = time.perf_counter()
    rec = _conclude(ran, inst, track, seed, command, limits)
    rec = dict(rec, timing=dict(rec["timing"], score_s=time.perf_counter() - t0,
                                **({"sandbox_s": ran.sandbox_s} if ran.sandbox_s is not None else {})))
    return seal(rec)


def _conclude(ran: Ran, inst: Instance, track: str, seed: int, command: str,
              limits: dict | None) -> dict[str, Any]:
    alpha = _evaluation(inst, limits)["alpha"]
    base = skeleton(ran.block, dataset_block(inst.dataset), track, seed,
                    inst.world.n_contingencies, command)
    if ran.expected is None:                                 # a reference row
        t0 = time.perf_counter()
        name = ran.method.name
        if name in SHORTCUTS:      # a shortcut is given k on the known-k track only
            outputs = reference_outputs(name, inst, seed, track)
        else:                      # the other rows do not depend on the track
            outputs = inst.reference_once(name, seed,
                                          lambda: reference_outputs(name, inst, seed, track))
        fit_s = round(time.perf_counter() - t0, 3)
        extra = {"summary": check_summary(outputs["summary"])} if "summary" in outputs else {}
        metrics = inst.scored_once(outputs, alpha, lambda: score(inst, outputs, alpha))
        return seal(dict(base, status="ok", error=None, metrics=metrics,
                         timing={"fit_s": fit_s, "predict_s": 0.0, "peak_memory_mb": None},
                         **extra))
    outcome, expected = ran.outcome, ran.expected
    timing = {"wall_s": outcome.wall_s, "cpu_s": outcome.cpu_s,
              "peak_memory_mb": outcome.peak_memory_mb}
    base["isolation"] = outcome.isolation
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
        return failure_record(base, stage, f"method {ran.method.name!r}: {error}", timing=timing,
                              log_tail=outcome.log_tail, traceback=tb)
    metrics = inst.scored_once(checked, alpha, lambda: score(inst, checked, alpha))
    return seal(dict(base, status="ok", error=None, timing=timing,
                     summary=checked.get("summary", {}), metrics=metrics))
