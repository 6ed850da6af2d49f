"""Where the runs happen: one picklable task function, and the executors that run it.

A run (one method on one dataset instance, seed and track) is an independent task described by
plain data: the method's name and hyper-parameters, the dataset's spec as JSON, the seed, the
track, and the dataset content hash and method code hash the submitter expects.  :func:`run_task`
does the whole run on whatever machine it lands on: it generates the instance into that
machine's data folder if it is missing (from the spec and the seed: data are never shipped),
checks that the data and the method's code hash to what the submitter expects, evaluates, and
returns the sealed record.  The submitter collects the records as they complete and writes each
one, once, itself (:func:`smcbench.records.write_record` writes atomically).

:func:`make_executor` gives a :class:`concurrent.futures.Executor`: local processes (the
default), threads, or a Dask cluster (``dask.distributed``, the optional ``dask`` extra).
"""
from __future__ import annotations

import asyncio
import datetime as _dt
import json
import multiprocessing
import os
import socket
import sys
import threading
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import fields
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from .dataset import Dataset, in_memory, open_folder
from .generate import generate
from .evaluation.confinement import die_with_parent, probe, protect_self
from .methods import MethodError, MethodSpec, locate, scorer_hash
from .records import SCHEMA, seal
from .scoring import REFERENCES
from .spec import DatasetSpec
from .storage import instance_dir, read_manifest

try:
    import fcntl
except ImportError:  # not a POSIX system: generation is still atomic, only not deduplicated
    fcntl = None

KINDS = ("process", "thread", "dask")
#: seconds to wait for a Dask scheduler to answer, and for it to have a worker
CONNECT_TIMEOUT_S = 10.0
#: lock file inside an instance folder, held while the instance is being generated
LOCK_NAME = ".generate.lock"
DASK_EXTRA = "--executor dask needs the 'dask' extra: pip install 'smcbench[dask]'"


class ExecutorError(ValueError):
    """A bad executor option (or an unusable cluster); one line naming the option."""


class TaskError(RuntimeError):
    """A task its worker refused to run: other data or other code than the submitter's."""


# -- task descriptions (plain data) ------------------------------------------------------------
def _spec_json(spec: DatasetSpec) -> dict[str, Any]:
    return json.loads(json.dumps(spec.to_json(), sort_keys=True))


def instance_task(spec: DatasetSpec, seed: int) -> dict[str, Any]:
    """What a worker needs to generate (or find) one instance: the spec and the seed."""
    return {"spec": _spec_json(spec), "pinned": dict(spec.content_sha256), "seed": int(seed)}


def run_description(method: MethodSpec, spec: DatasetSpec, seed: int, tracks: Sequence[str], *,
                    code_sha256: str | None, content_sha256: str | None, command: str = "",
                    limits: dict | None = None, private: bool = False,
                    hide: Sequence[str] = ()) -> dict[str, Any]:
    """The runs of one method on one instance, in ``tracks``, as plain data.

    ``private``: the worker draws fresh instance and test seeds itself (they never exist in
    the submitting process), simulates the instance in memory, and runs every track on it under
    full confinement.  ``hide``: more folders the method must not see (a signing key's).
    """
    return {**instance_task(spec, seed),
            "method": {"name": method.name, "params": dict(method.params)}, "tracks": list(tracks),
            "code_sha256": code_sha256, "content_sha256": content_sha256, "command": command,
            "limits": dict(limits or {}), "private": bool(private), "hide": [str(p) for p in hide]}


def spec_from_task(task: dict[str, Any]) -> DatasetSpec:
    """The :class:`DatasetSpec` of a task's spec JSON (with the pinned hashes beside it)."""
    raw = dict(task["spec"])
    known = {f.name for f in fields(DatasetSpec)} - {"content_sha256"}
    unknown = sorted(set(raw) - known)
    if unknown:       # a newer submitter: this worker would silently simulate something else
        raise TaskError(f"on {socket.gethostname()}: dataset {raw.get('name')!r} has spec "
                        f"field(s) {', '.join(unknown)} this smcbench does not know (upgrade it)")
    raw["version"] = str(raw["version"])
    return DatasetSpec(**raw, content_sha256=dict(task.get("pinned") or {}))


# -- the worker's side -------------------------------------------------------------------------
@contextmanager
def _file_lock(path: Path) -> Iterator[None]:
    """An exclusive ``flock`` on ``path`` (threads and processes of one machine, and NFSv4);
    where the file system has no locks, none (generation stays atomic)."""
    with open(path, "a") as f:
        try:
            locked = fcntl is not None and fcntl.flock(f.fileno(), fcntl.LOCK_EX) is None
        except OSError:
            locked = False
        try:
            yield
        finally:
            if locked:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def generate_here(spec: DatasetSpec, seed: int) -> Path:
    """Generate (or find) an instance in this machine's data folder.

    Generation is already safe to race (temporary files, renamed, the manifest last, and the
    bytes are deterministic); the lock only keeps two local workers from doing the work twice.
    """
    folder = instance_dir(spec, seed)
    folder.mkdir(parents=True, exist_ok=True)
    with _file_lock(folder / LOCK_NAME):
        return generate(spec, seed, out=folder)


def prepare_instance(task: dict[str, Any]) -> dict[str, Any]:
    """Task: generate (or find) an instance where it runs; return its content hash."""
    spec = spec_from_task(task)
    folder = generate_here(spec, task["seed"])
    return {"content_sha256": read_manifest(folder)["content_sha256"],
            "pinned": spec.content_sha256.get(str(task["seed"])) or None,
            "host": socket.gethostname()}


#: per thread, the last dataset a task opened and its scoring cache (consecutive tasks on the
#: same instance, as the submitters order them, load and prepare it once)
_held: dict[int, tuple] = {}
_held_lock = threading.Lock()


def _dataset(spec: DatasetSpec, seed: int) -> tuple[Dataset, dict]:
    folder = generate_here(spec, seed)
    key = ("folder", str(folder), read_manifest(folder)["content_sha256"])
    me = threading.get_ident()
    with _held_lock:
        held = _held.pop(me, None)              # let the previous instance go first
    if held is not None and held[0] == key:
        ds, cache = held[1], held[2]
    else:
        del held
        ds, cache = open_folder(folder), {}
    with _held_lock:
        _held[me] = (key, ds, cache)
    return ds, cache


def release_datasets() -> int:
    """Drop the datasets tasks keep between them (run on the workers when a submitter is done)."""
    with _held_lock:
        n = len(_held)
        _held.clear()
    return n


def method_code_hash(name: str) -> str:
    """The code hash a record of method ``name`` carries (a reference row: the scorer's); the
    method's files are read, never imported."""
    return scorer_hash() if name in REFERENCES else locate(name).code_sha256


def run_task(task: dict[str, Any]) -> list[dict[str, Any]]:
    """Task: the runs of one method on one instance, done wherever it lands; returns the sealed
    records, one per track (written by the caller).

    Raises :class:`TaskError` (without running) when this machine's data or method code differ
    from the submitter's, or when a private-seed task cannot be fully confined here; method
    faults are error records, as in :func:`smcbench.evaluate.run_one`.
    """
    import secrets
    from .evaluate import conclude, run_method_on
    host = socket.gethostname()
    spec, seed, private = spec_from_task(task), int(task["seed"]), bool(task.get("private"))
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
        ds = in_memory(spec, secrets.randbits(63), test_seed=secrets.randbits(63),
                       observable_only=True)
        cache: dict = {}
    else:
        ds, cache = _dataset(spec, seed)
        expected = task.get("content_sha256")
        if expected and ds.content_sha256 != expected:
            raise TaskError(f"on {host}: dataset {spec.name!r} seed {seed} has content "
                            f"{ds.content_sha256[:16]} here, the submitter expects {expected[:16]} "
                            f"(another numpy or CPU?); not run")
    # every track's method runs before any truth is read (a private instance simulates its
    # truth only now); then each is scored
    ran = [run_method_on(method, ds, track, seed, task.get("limits"), cache,
                         require_full=private, hide=task.get("hide") or ())
           for track in task["tracks"]]
    out = []
    for track, r in zip(task["tracks"], ran):
        rec = conclude(r, ds, track, seed, task.get("command", ""), task.get("limits"), cache)
        if private:
            rec = dict(rec)
            rec["dataset"] = dict(rec["dataset"], private_seed=ds.test_seed,
                                  private_instance_seed=ds.seed)
            rec = seal(rec)
        out.append(rec)
    return out


def worker_environment() -> dict[str, str]:
    """What a worker runs with (checked against the submitter's when connecting)."""
    from .storage import data_dir
    from .versions import package_versions
    return {"host": socket.gethostname(), "python": sys.version.split()[0],
            "data": str(data_dir()), **package_versions(("numpy", "scipy", "scikit-learn"))}


# -- the submitter's side ----------------------------------------------------------------------
def one_line(exc: BaseException) -> str:
    """An exception that came back from a task, as one line."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, TaskError):
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def completed(pool: Executor, fn: Callable[[dict], Any],
              tasks: Sequence[dict]) -> Iterator[tuple[int, Any, BaseException | None]]:
    """Submit ``fn(task)`` for every task; yield ``(index, result, exception)`` as each ends."""
    futures: dict[Future, int] = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
    try:
        for fut in as_completed(futures):
            exc = fut.exception()
            yield futures[fut], None if exc is not None else fut.result(), exc
    finally:
        for fut in futures:        # an interrupted submitter drops what has not started
            fut.cancel()


def failure_records(task: dict[str, Any], message: str) -> list[dict[str, Any]]:
    """The error records of a task that did not come back (refused, or its worker died).

    They name the data and code the submitter expected, so they sit with the others in
    results/ and are retried by the next ``smcbench reproduce``.
    """
    from .evaluate import versions
    spec = spec_from_task(task)
    name = task["method"]["name"]
    method = {"name": name, "label": MethodSpec(name).label, "params": task["method"]["params"],
              "reference": name in REFERENCES, "code_sha256": task.get("code_sha256"), "code": ""}
    dataset = {"name": spec.name, "version": spec.version, "instance": spec.instance_name,
               "seed": task["seed"], "content_sha256": task.get("content_sha256") or "",
               "overrides": spec.overrides, "private_seed": None}
    world = spec.make_world(task["seed"])
    date = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d")
    return [seal({"schema": SCHEMA, "method": method, "dataset": dataset, "track": track,
                  "seed": task["seed"],
                  "n_contingencies": world.n_contingencies if track == "known-k" else None,
                  "versions": versions(), "command": task.get("command", ""), "date": date,
                  "status": "error", "metrics": {}, "timing": {},
                  "error": {"stage": "worker", "message": message, "log_tail": ""}})
            for track in task["tracks"]]


def _worker_start() -> None:
    """Initializer of local worker processes: non-dumpable, and gone when the submitter is
    (SIGKILL of the submitter included: the kernel kills us, a watchdog makes sure).  Ctrl-C
    is the submitter's to handle: it kills us (:func:`stop`), and our sandboxes die with us."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    protect_self()
    die_with_parent()
    parent = os.getppid()

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            threading.Event().wait(0.5)
    threading.Thread(target=watch, daemon=True, name="smcbench-watchdog").start()


def stop(pool: Executor) -> None:
    """End every run in progress now (Ctrl-C): local worker processes are killed, with their
    methods' sandboxes; runs in this process's threads are stopped."""
    from .evaluation import sandbox
    sandbox.stop_all()
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            proc.kill()
        except (OSError, AttributeError):
            pass


# -- executors ---------------------------------------------------------------------------------
def make_executor(kind: str = "process", jobs: int = 1, scheduler: str | None = None) -> Executor:
    """The executor of ``--executor KIND --jobs N --scheduler ADDRESS``.

    ``process``: ``jobs`` local processes (spawned, not forked; ``jobs=1`` runs in this process);
    ``thread``: ``jobs`` threads of this process; ``dask``: the workers of the Dask cluster whose
    scheduler is at ``scheduler`` (``tcp://HOST:8786``, or a ``--scheduler-file`` JSON), who set
    the parallelism (``jobs`` is not used).  Raises :class:`ExecutorError` naming the option.
    """
    if kind not in KINDS:
        raise ExecutorError(f"--executor {kind!r}: expected one of {', '.join(KINDS)}")
    if scheduler is not None and kind != "dask":
        raise ExecutorError(f"--scheduler needs --executor dask (not --executor {kind})")
    if kind == "dask":
        if not scheduler:
            raise ExecutorError("--executor dask needs --scheduler ADDRESS (e.g. tcp://HOST:8786)")
        return DaskExecutor.connect(scheduler)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ExecutorError(f"--jobs {jobs!r}: must be a whole number, at least 1")
    if kind == "thread" or jobs == 1:
        return ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="smcbench-run")
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_start)


def executor_label(pool: Executor) -> str:
    if isinstance(pool, DaskExecutor):
        return pool.label
    n = getattr(pool, "_max_workers", None)
    if isinstance(pool, ProcessPoolExecutor):
        return f"{n} local processes"
    if isinstance(pool, ThreadPoolExecutor):
        return "this process" if n == 1 else f"{n} threads"
    return type(pool).__name__


class DaskExecutor(Executor):
    """The workers of a Dask cluster, behind the :class:`concurrent.futures.Executor` surface
    (``distributed.Client.get_executor``); shutting it down closes its client."""

    def __init__(self, client, address: str, workers: dict[str, dict[str, str]]):
        self.client, self.address, self.workers = client, address, workers
        self._inner = client.get_executor(pure=False)     # every task runs, none is deduplicated
        here = worker_environment()
        self.warnings = [f"worker {w} ({env.get('host')}) has {pkg} {env.get(pkg)} (here {here[pkg]})"
                         for w, env in sorted(workers.items())
                         for pkg in ("smcbench", "python", "numpy") if env.get(pkg) != here[pkg]]

    @property
    def label(self) -> str:
        threads = sum(self.client.nthreads().values())
        return (f"the Dask cluster at {self.address} ({len(self.workers)} worker(s), "
                f"{threads} thread(s))")

    @classmethod
    def connect(cls, scheduler: str, timeout: float | None = None) -> "DaskExecutor":
        timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
        try:
            import distributed
        except ImportError:
            raise ExecutorError(DASK_EXTRA) from None
        address = _scheduler_address(scheduler)
        _probe(address, scheduler, timeout)
        client = distributed.Client(address, timeout=timeout, set_as_default=False)
        try:
            try:
                client.wait_for_workers(1, timeout=timeout)
            except Exception:
                raise ExecutorError(f"--scheduler {scheduler}: the scheduler has no worker after "
                                    f"{timeout:g} s (start one: dask worker {address})") from None
            try:
                workers = client.run(worker_environment)
            except Exception as exc:
                raise ExecutorError(f"--scheduler {scheduler}: a worker cannot run smcbench "
                                    f"({one_line(exc)}); install smcbench on every worker") from None
        except BaseException:
            client.close()
            raise
        return cls(client, address, workers)

    def submit(self, fn, /, *args, **kwargs) -> Future:
        return self._inner.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        try:
            self._inner.shutdown(wait=wait and not cancel_futures)
            try:                                    # the workers outlive us: free their memory
                self.client.run(release_datasets)
            except Exception:
                pass
        finally:
            self.client.close()


def _scheduler_address(scheduler: str) -> str:
    """An address as given, or the one in a scheduler file (``dask scheduler --scheduler-file``)."""
    path = Path(scheduler)
    if path.suffix == ".json" or path.is_file():
        try:
            return str(json.loads(path.read_text())["address"])
        except (OSError, ValueError, KeyError, TypeError):
            raise ExecutorError(f"--scheduler {scheduler}: not a readable Dask scheduler file "
                                f"(JSON with an 'address')") from None
    return scheduler


def _probe(address: str, given: str, timeout: float) -> None:
    """Ask the scheduler who it is, so that an unreachable or wrong address fails in one line
    (and within ``timeout``) before a ``Client`` is built."""
    try:
        from distributed.core import rpc
        asyncio.get_running_loop()
        return               # called from an event loop (a notebook): the Client's timeout applies
    except ImportError:      # another distributed layout: likewise
        return
    except RuntimeError:     # no running loop: probe
        pass

    async def identity():
        async with rpc(address, timeout=timeout) as r:
            return await r.identity()
    try:
        info = asyncio.run(asyncio.wait_for(identity(), timeout + 1))
    except ValueError as exc:                 # a malformed address or an unknown scheme
        raise ExecutorError(f"--scheduler {given}: {str(exc).strip()[:200]}") from None
    except Exception as exc:
        reason = ("" if isinstance(exc, (asyncio.TimeoutError, TimeoutError))
                  or "timed out" in str(exc).lower() else
                  " (a server answered, not in Dask's protocol)" if isinstance(exc, MemoryError)
                  else f" ({one_line(exc)[:200]})")
        raise ExecutorError(f"--scheduler {given}: no Dask scheduler answered within "
                            f"{timeout:g} s{reason}") from None
    if not isinstance(info, dict) or info.get("type") != "Scheduler":
        raise ExecutorError(f"--scheduler {given}: the server there is not a Dask scheduler")


__all__ = ["make_executor", "run_task", "prepare_instance", "run_description", "instance_task",
           "completed", "failure_records", "ExecutorError", "TaskError", "DaskExecutor", "KINDS"]
