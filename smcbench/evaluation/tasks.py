"""The runs as tasks: plain-data descriptions, and the function that does them where they land.

A run (one method on one dataset instance, seed and track) is an independent task described by
plain data: the method's name and hyper-parameters, the dataset's spec as JSON, the seed, the
track, and the dataset content hash and method code hash the submitter expects.  :func:`run_task`
does the whole run on whatever machine it lands on: it generates the instance into that
machine's data folder if it is missing (from the spec and the seed: data are never shipped),
checks that the data and the method's code hash to what the submitter expects, runs and scores
(:mod:`smcbench.evaluation.run`), and returns the sealed records.  The submitter collects them
as they complete and writes each one, once, itself.
"""
from __future__ import annotations

import json
import secrets
import socket
import threading
import time
from pathlib import Path
from typing import Any, Sequence

from ..dataset import in_memory, open_folder
from ..generate import generate_here
from ..storage import instance_dir, read_manifest, verify
from ..methods import MethodError, MethodSpec, locate, scorer_hash
from ..records import seal
from ..spec import DatasetSpec, SpecError
from ..states import precompute_states
from .confinement import probe
from .instance import Instance
from .references import REFERENCES, check_reference_name
from .run import conclude, failure_record, run_method_on, skeleton


class TaskError(RuntimeError):
    """A task its worker refused to run: other data or other code than the submitter's."""


# -- task descriptions (plain data) ------------------------------------------------------------
def _spec_json(spec: DatasetSpec) -> dict[str, Any]:
    return json.loads(json.dumps(spec.to_json(), sort_keys=True))


def instance_task(spec: DatasetSpec, seed: int, folder: str | None = None) -> dict[str, Any]:
    """What a worker needs to generate (or find) one instance: the spec and the seed, or the
    folder that holds it (a dataset that cannot be generated, such as an imported recording;
    it must be at the same path on every worker)."""
    out = {"spec": _spec_json(spec), "pinned": dict(spec.content_sha256), "seed": int(seed)}
    if folder is not None:
        out["folder"] = str(folder)
    return out


def run_description(method: MethodSpec, spec: DatasetSpec, seed: int, tracks: Sequence[str], *,
                    code_sha256: str | None, content_sha256: str | None, command: str = "",
                    limits: dict | None = None, private: bool = False,
                    hide: Sequence[str] = (), folder: str | None = None) -> dict[str, Any]:
    """The runs of one method on one instance, in ``tracks``, as plain data.

    ``private``: the worker draws fresh instance and test seeds itself (they never exist in
    the submitting process), simulates the instance in memory, and runs every track on it under
    full confinement.  ``hide``: more paths the method must not see (a signing key file).
    """
    return {**instance_task(spec, seed, folder),
            "method": {"name": method.name, "params": dict(method.params)}, "tracks": list(tracks),
            "code_sha256": code_sha256, "content_sha256": content_sha256, "command": command,
            "limits": dict(limits or {}), "private": bool(private), "hide": [str(p) for p in hide]}


def spec_from_task(task: dict[str, Any]) -> DatasetSpec:
    """The :class:`DatasetSpec` of a task's spec JSON (with the pinned hashes beside it); a spec
    this smcbench cannot read (a newer submitter's) is refused: the worker would silently
    simulate something else."""
    try:
        return DatasetSpec.from_json(task["spec"], dict(task.get("pinned") or {}))
    except SpecError as exc:
        raise TaskError(f"on {socket.gethostname()}: {exc} (upgrade smcbench here?)") from None


# -- the worker's side -------------------------------------------------------------------------
def prepare_instance(task: dict[str, Any]) -> dict[str, Any]:
    """Task: generate (or find) an instance where it runs, and store the toolkit's
    discretisation of its train observations for the baselines' runs
    (:func:`smcbench.states.precompute_states`); return its content hash."""
    spec = spec_from_task(task)
    t0 = time.perf_counter()
    folder = Path(task["folder"]) if task.get("folder") else generate_here(spec, task["seed"])
    t1 = time.perf_counter()
    ds = open_folder(folder)
    precompute_states(ds.observations("train"), int(task["seed"]),
                      int(spec.evaluation["threads"]), others=(ds.observations("test"),))
    return {"content_sha256": read_manifest(folder)["content_sha256"],
            "pinned": spec.content_sha256.get(str(task["seed"])) or None,
            "host": socket.gethostname(), "generate_s": t1 - t0,
            "precompute_s": time.perf_counter() - t1}


#: per thread, the last instance a task opened (consecutive tasks on the same instance, as the
#: submitters order them, load, check and prepare it once)
_held: dict[int, tuple] = {}
_held_lock = threading.Lock()


def _stamp(folder: Path) -> tuple[int, int, int, int]:
    """What identifies a manifest file on disk: a regenerated instance gets another one."""
    st = (folder / "manifest.json").stat()
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def _instance(spec: DatasetSpec, seed: int, folder: str | None = None) -> Instance:
    """The instance of ``(spec, seed)``, generated or found and deeply checked
    (:func:`smcbench.generate.generate_here`) when first opened; a consecutive task on the same
    folder, with the same manifest file, gets the same loaded (and checked) instance back.
    ``folder``: an instance that cannot be generated (an imported recording), deeply verified
    (:func:`smcbench.storage.verify`) where it is."""
    given = Path(folder) if folder else None
    folder = given if given is not None else instance_dir(spec, seed)
    me = threading.get_ident()
    with _held_lock:
        held = _held.pop(me, None)              # let the previous instance go first
    try:
        same = held is not None and held[0] == str(folder) and held[1] == _stamp(folder)
    except OSError:
        same = False
    if same:
        inst = held[2]
    else:
        del held
        if given is not None:
            verify(given)
        else:
            folder = generate_here(spec, seed)
        inst = Instance(open_folder(folder))
    with _held_lock:
        _held[me] = (str(folder), _stamp(folder), inst)
    return inst


def release_datasets() -> int:
    """Drop the datasets tasks keep between them (run on the workers when a submitter is done)."""
    with _held_lock:
        n = len(_held)
        _held.clear()
    return n


def method_code_hash(name: str) -> str:
    """The code hash a record of method ``name`` carries (a reference row: the scorer's); the
    method's files are read, never imported."""
    check_reference_name(name)
    return scorer_hash() if name in REFERENCES else locate(name).code_sha256


def run_task(task: dict[str, Any]) -> list[dict[str, Any]]:
    """Task: the runs of one method on one instance, done wherever it lands; returns the sealed
    records, one per track (written by the caller).

    Raises :class:`TaskError` (without running) when this machine's data or method code differ
    from the submitter's, or when a private-seed task cannot be fully confined here; method
    faults are error records, as in :func:`smcbench.evaluate.run_one`.
    """
    host = socket.gethostname()
    spec, seed, private = spec_from_task(task), int(task["seed"]), bool(task.get("private"))
    load_s = None
    method = MethodSpec(task["method"]["name"], dict(task["method"]["params"]))
    try:
        code = method_code_hash(method.name)
    except MethodError as exc:
        raise TaskError(f"on {host}: {exc} (a method must be importable on every worker)") from None
    expected = task.get("code_sha256")
    if expected and code != expected:
        raise TaskError(f"on {host}: method {method.name!r} has code hash {code[:16]} here, the "
                        f"submitter's is {expected[:16]} (another version installed?); not run")
    if private:
        if method.name not in REFERENCES:
            lacking = probe()
            if lacking:
                raise TaskError(f"on {host}: --private-seed needs full confinement of the "
                                f"method, missing here: {lacking[0]}")
        # drawn here, where the method's process cannot read them; the instance exists in this
        # process's memory only, and its truth is simulated again once the predictions are in
        inst = Instance(in_memory(spec, secrets.randbits(63), test_seed=secrets.randbits(63),
                                  observable_only=True))
    else:
        t0 = time.perf_counter()
        inst = _instance(spec, seed, task.get("folder"))
        inst.train, inst.test, inst.queries              # read now: the profile's loading stage
        load_s = time.perf_counter() - t0
        expected = task.get("content_sha256")
        if expected and inst.dataset.content_sha256 != expected:
            raise TaskError(f"on {host}: dataset {spec.name!r} seed {seed} has content "
                            f"{inst.dataset.content_sha256[:16]} here, the submitter expects {expected[:16]} "
                            f"(another numpy or CPU?); not run")
    # every track's method runs before any truth is read (a private instance simulates its
    # truth only now); then each is scored
    ran = [run_method_on(method, inst, track, seed, task.get("limits"),
                         require_full=private, hide=task.get("hide") or ())
           for track in task["tracks"]]
    out = []
    for track, r in zip(task["tracks"], ran):
        rec = conclude(r, inst, track, seed, task.get("command", ""), task.get("limits"))
        if private:
            rec = dict(rec)
            rec["dataset"] = dict(rec["dataset"], private_seed=inst.dataset.test_seed,
                                  private_instance_seed=inst.dataset.seed)
            rec = seal(rec)
        if load_s is not None and not out:           # the task's loading, on its first record
            rec = seal(dict(rec, timing=dict(rec["timing"], load_s=load_s)))
        out.append(rec)
    return out


def run_group(task: dict[str, Any]) -> list[dict[str, Any]]:
    """Task: several run descriptions (``task["runs"]``, :func:`run_description`), done one
    after the other in this worker, so that runs on the same instance load it, and the
    evaluator's scoring prerequisites, once (:func:`_instance`); returns all their records.

    Each method still runs alone in its own sandbox.  A run refused or failed here (its
    :class:`TaskError`, an error of the evaluator) becomes that run's error records
    (:func:`failure_records`); the others go on.
    """
    from .sandbox import Interrupted
    out: list[dict[str, Any]] = []
    for run in task["runs"]:
        try:
            out.extend(run_task(run))
        except Interrupted:
            raise
        except Exception as exc:  # noqa: BLE001 - one run's failure is that run's record
            out.extend(failure_records(run, one_line(exc)))
    return out


# -- the submitter's side ----------------------------------------------------------------------
def one_line(exc: BaseException) -> str:
    """An exception that came back from a task, as one line."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, TaskError):
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def failure_records(task: dict[str, Any], message: str) -> list[dict[str, Any]]:
    """The error records of a task that did not come back (refused, or its worker died).

    They name the data and code the submitter expected, so they sit with the others in
    results/ and are retried by the next ``smcbench reproduce``.
    """
    spec = spec_from_task(task)
    name = task["method"]["name"]
    method = {"name": name, "label": MethodSpec(name).label, "params": task["method"]["params"],
              "reference": name in REFERENCES, "code_sha256": task.get("code_sha256"), "code": ""}
    dataset = {"name": spec.name, "version": spec.version, "instance": spec.instance_name,
               "seed": task["seed"], "content_sha256": task.get("content_sha256") or "",
               "overrides": spec.overrides, "private_seed": None}
    k = spec.make_world(task["seed"]).n_contingencies
    return [failure_record(skeleton(method, dataset, track, task["seed"], k,
                                    task.get("command", "")), "worker", message)
            for track in task["tracks"]]


__all__ = ["run_task", "run_group", "prepare_instance", "run_description", "instance_task", "spec_from_task",
           "failure_records", "method_code_hash", "release_datasets", "one_line", "TaskError"]
