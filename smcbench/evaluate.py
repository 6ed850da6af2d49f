"""Evaluate a method: submit its runs (every dataset, seed and track) and write their records.

One run is :mod:`smcbench.evaluation` (run confined, check the reply, score, build the record);
here the runs are described as tasks (:mod:`smcbench.evaluation.tasks`), handed to an executor
(:mod:`smcbench.executors`), and their records written and signed as they come back.  What is
scored, and why, is said in :mod:`smcbench.evaluation.scoring`.
"""
from __future__ import annotations

import logging
import shlex
import sys
from concurrent.futures import Executor
from pathlib import Path
from typing import Any, Iterable, Sequence

from . import executors as ex
from . import progress
from .dataset import Dataset
from .evaluation import confinement, sandbox
from .evaluation import tasks as tk
from .evaluation.outputs import EXPECTED_OUTPUT_FORMAT, OutputError, check_outputs
from .evaluation.references import REFERENCES
from .evaluation.run import TRACKS, run_one
from .evaluation.scoring import score
from .methods import MethodSpec
from .records import Record, is_current, read_record, record_path, write_record
from .spec import DatasetSpec, SpecError, resolve
from .worlds import WORLDS

logger = logging.getLogger(__name__)


def run_line(rec: Record | dict[str, Any]) -> str:
    """One line saying what a record is and how it ended: its world's headline score, its bits
    gained and its time, or where it failed."""
    r = Record.from_dict(rec)
    head = f"{r.dataset.name} seed {r.seed} {r.track} {r.method.label}"
    if not r.ok:
        return f"{head}: failed at {r.error.stage if r.error else '?'} (see the error below)"
    try:
        world = WORLDS[resolve(r.dataset.name).world]
        name, title = world.headline, world.headline_title
    except (SpecError, KeyError):
        name, title = "ari", "ARI"
    value = r.metric(name)
    score = f"{title} {value:.3f}" if isinstance(value, (int, float)) else "no headline score"
    took = r.timing.get("wall_s") if r.timing.get("wall_s") is not None else r.timing.get("fit_s")
    bits = r.metric("bits_gained")
    return (f"{head}: {score}" + (f", {bits:+.2f} bits" if isinstance(bits, (int, float)) else "")
            + (f", {took:.1f} s" if took else ""))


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
             command: str | None = None, force: bool = False,
             jobs: int = 1,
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
    confinement.protect_self()
    mspec = method if isinstance(method, MethodSpec) else MethodSpec(method)
    # fail early, in this process, on a bad name; the workers must find the same code
    code = tk.method_code_hash(mspec.name)
    items = list(dataset) if isinstance(dataset, (list, tuple)) else [dataset]
    # a dataset folder (an imported recording) is evaluated where it is: it cannot be generated
    folders = [Path(d) if not isinstance(d, DatasetSpec) and Path(d).is_dir() else None
               for d in items]
    specs = [d if isinstance(d, DatasetSpec) else folder_spec(f) if f is not None
             else resolve(d, overrides) for d, f in zip(items, folders)]
    # a reference row a dataset's world cannot compute is not run there (said, not an error)
    applicable = [mspec.name not in spec.make_world().not_applicable() for spec in specs]
    for spec, ok in zip(specs, applicable):
        if not ok:
            logger.warning(f"{mspec.label} is not applicable to {spec.name}: "
                           f"{spec.make_world().not_applicable()[mspec.name]}; not run")
    specs = [s for s, ok in zip(specs, applicable) if ok]
    folders = [f for f, ok in zip(folders, applicable) if ok]
    if not specs:
        return []
    if private_seed and any(folders):
        raise SpecError("--private-seed draws a fresh instance: a dataset folder holds only "
                        "its own")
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
    pool = executor if isinstance(executor, Executor) else ex.make_executor(executor, jobs, scheduler)
    hide = [str(Path(sign_key).expanduser().resolve())] if sign_key is not None else []
    sandbox.resume()
    try:
        return _evaluate_on(pool, mspec, code, specs, list(seeds), list(tracks), results,
                            private_seed, limits, command, key, hide, force, folders)
    except KeyboardInterrupt:
        ex.stop(pool)             # the runs in progress end now, their methods' trees killed
        raise
    finally:
        if pool is not executor:
            pool.shutdown(wait=True, cancel_futures=True)


def _evaluate_on(pool, mspec: MethodSpec, code: str, specs: list[DatasetSpec], seeds: list[int],
                 tracks: list[str], results: Path | None, private_seed: bool,
                 limits: dict | None, command: str, key, hide: list[str],
                 force: bool = False, folders: list[Path | None] | None = None) -> list[dict]:
    """:func:`evaluate`'s submitting side: prepare the instances, run, write as records come."""
    from .files import remove_stale_temporaries
    folders = folders or [None] * len(specs)
    instances = [(spec, seed) for spec in specs for seed in seeds]
    where = [str(f) if f is not None else None for f in folders for _ in seeds]
    content: list[str | None] = [None] * len(instances)
    if not private_seed:   # generated where they are used; the hash each task must find is the first one's
        logger.info(f"preparing {len(instances)} dataset instance(s) (generated where missing)")
        for i, info, exc in ex.completed(pool, tk.prepare_instance,
                                         [tk.instance_task(s, seed, folder=f) for (s, seed), f
                                          in zip(instances, where)]):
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
    tasks = [tk.run_description(mspec, spec, seed, group, code_sha256=code,
                                content_sha256=content[i], command=command, limits=limits,
                                private=private_seed, hide=hide, folder=where[i])
             for i, (spec, seed) in enumerate(instances) for group in groups]
    out: list[list[dict] | None] = [None] * len(tasks)
    # resume: a record made by this code on this data and dataset version with these overrides
    # is kept (not for verification runs, whose seeds are fresh each time, nor for runs to be
    # signed)
    todo = list(range(len(tasks)))
    if results is not None and not (force or private_seed or key is not None):
        todo = []
        for i, task in enumerate(tasks):
            spec, seed = instances[i // len(groups)]
            path = record_path(Path(results), {
                "method": {"name": mspec.name, "params": mspec.params, "label": mspec.label},
                "dataset": {"name": spec.name, "private_seed": None},
                "track": task["tracks"][0], "seed": seed})
            if is_current(path, code, task["content_sha256"], spec.overrides, spec.version):
                out[i] = [read_record(path)]
            else:
                todo.append(i)
        if len(todo) < len(tasks):
            logger.info(f"keeping {len(tasks) - len(todo)} finished record(s) made by the same "
                        f"code on the same data (--force to redo them)")
    done, total = 0, len(todo) * (len(tracks) if private_seed else 1)
    if total:
        logger.info(f"running {mspec.label}: {total} run(s) on {ex.executor_label(pool)}")
    with progress.bar(total, mspec.label) as bar:
        for j, recs, exc in ex.completed(pool, tk.run_task, [tasks[i] for i in todo]):
            i = todo[j]
            if exc is not None:
                recs = tk.failure_records(tasks[i], tk.one_line(exc))
            if key is not None:
                from .signing import sign_record
                recs = [sign_record(r, key) for r in recs]
            for rec in recs:
                if results is not None:
                    write_record(Path(results), rec)
                done += 1
                logger.info(f"[{done}/{total}] finished {run_line(rec)}")
                bar.update()
            out[i] = recs
    return [r for recs in out for r in recs or []]


def folder_spec(folder: Path) -> DatasetSpec:
    """The spec of a dataset folder, as its manifest records it.  Each run's task then carries
    the folder and its content hash (checked where the run lands), and every run seed is a
    method seed on the one instance the folder holds."""
    from .storage import read_manifest
    manifest = read_manifest(folder)
    return DatasetSpec.from_json(manifest["spec"], {})


def load_spec(spec: DatasetSpec, seed: int) -> Dataset:
    """Load (generating if needed) the public instance of a resolved spec."""
    from .dataset import open_folder
    from .generate import generate
    from .storage import instance_dir
    folder = instance_dir(spec, seed)
    generate(spec, seed, out=folder)
    return open_folder(folder)


__all__ = ["evaluate", "run_one", "score", "check_outputs", "EXPECTED_OUTPUT_FORMAT", "TRACKS",
           "REFERENCES", "OutputError", "parse_seeds", "run_line", "load_spec"]
