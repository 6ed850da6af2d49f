"""A Dask cluster as an executor of the runs (the optional ``dask`` extra).

:class:`DaskExecutor` puts the workers of a running ``dask.distributed`` cluster behind the
:class:`concurrent.futures.Executor` surface; connecting probes the scheduler first, so a wrong
or unreachable address is one line within the timeout, and compares each worker's smcbench,
Python and numpy with this machine's (:func:`worker_environment`).
"""
from __future__ import annotations

import asyncio
import json
import socket
import sys
from concurrent.futures import Executor, Future
from pathlib import Path

from .evaluation.tasks import one_line, release_datasets

#: seconds to wait for a Dask scheduler to answer, and for it to have a worker
CONNECT_TIMEOUT_S = 10.0
DASK_EXTRA = "--executor dask needs the 'dask' extra: pip install 'smcbench[dask]'"


class ExecutorError(ValueError):
    """A bad executor option (or an unusable cluster); one line naming the option."""


def worker_environment() -> dict[str, str]:
    """What a worker runs with (checked against the submitter's when connecting)."""
    from .storage import data_dir
    from .versions import package_versions
    return {"host": socket.gethostname(), "python": sys.version.split()[0],
            "data": str(data_dir()), **package_versions(("numpy", "scipy", "scikit-learn"))}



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
