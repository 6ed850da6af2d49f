"""Where the runs happen: local executors (processes or threads), or a Dask cluster's.

:func:`make_executor` gives a :class:`concurrent.futures.Executor` for ``--executor KIND --jobs
N --scheduler ADDRESS``: local processes (the default; spawned, each non-dumpable and gone with
the submitter), threads, or the workers of a Dask cluster (:mod:`smcbench.cluster`).
:func:`completed` submits tasks (:mod:`smcbench.evaluation.tasks`) and yields them as they end;
:func:`stop` ends every run in progress at once (Ctrl-C).
"""
from __future__ import annotations

import multiprocessing
import os
import threading
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from typing import Any, Callable, Iterator, Sequence

from .cluster import DaskExecutor, ExecutorError
from .evaluation import sandbox
from .evaluation.confinement import die_with_parent, protect_self
from .evaluation.tasks import TaskError

KINDS = ("process", "thread", "dask")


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


__all__ = ["make_executor", "executor_label", "completed", "stop", "ExecutorError", "TaskError",
           "KINDS"]
