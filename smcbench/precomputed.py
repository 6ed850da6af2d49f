"""Pure toolkit results computed once per instance by the evaluator and read by the methods.

The paper's discretisations (k-means states of the wall's ``(sensor, motor)``, the retina's
field codebook) are the same for every baseline and both tracks of an instance, and they are
most of a baseline's run.  This is a content-addressed store of such results:

* **Key:** SHA-256 of what the result is a pure function of: its kind, its parameters, the
  input arrays' dtype, shape and bytes, the numpy and scikit-learn versions and the BLAS/OpenMP
  thread counts in effect (:func:`key`).  A result computed under other inputs or settings has
  another key, so a lookup can miss but never return another computation's result.
* **Writer:** only the evaluator, as part of its trusted data preparation
  (:func:`smcbench.states.precompute_states`, called where an instance is prepared), outside
  every method's sandbox; entries are ``.npz`` files written under a temporary name and renamed.
* **Readers:** the toolkit's discretisers inside a method's run (:class:`smcbench.states.KMeansStates`,
  :func:`smcbench.states.field_codebook`).  A sandbox sees the folder read-only (its root is a
  read-only bind), so no submission can write an entry another method reads; entries are read
  with ``allow_pickle=False``.  The evaluator never reads them: no score depends on the store.

It holds only functions of a public instance's *train observations*, which every method is given
anyway; private-seed instances are never prepared.  ``$SMCBENCH_PRECOMPUTED`` sets the folder
(default ``~/.cache/smcbench-precomputed``, beside the data folder that sandboxes hide); an empty
value turns the store off.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["ENV", "store_dir", "key", "load", "save"]

#: the environment variable naming the folder (passed into the sandbox by the evaluator)
ENV = "SMCBENCH_PRECOMPUTED"
#: bump when the meaning of an entry changes
FORMAT = 1


def store_dir() -> Path | None:
    """The store's folder, or ``None`` when ``$SMCBENCH_PRECOMPUTED`` is set empty."""
    value = os.environ.get(ENV)
    if value is None:
        return Path("~/.cache/smcbench-precomputed").expanduser()
    return Path(value).expanduser() if value else None


def _threads() -> list[int]:
    """The thread counts of the loaded BLAS and OpenMP libraries (results may depend on them)."""
    from threadpoolctl import threadpool_info
    return sorted({int(i.get("num_threads", 0)) for i in threadpool_info()})


def key(kind: str, params: Mapping[str, Any], *arrays: np.ndarray) -> str:
    """The content address of ``kind`` computed with ``params`` on ``arrays``."""
    from importlib.metadata import version     # not ``import sklearn``: a method's process
    h = hashlib.sha256()                       # that reads the store never imports it
    head = {"format": FORMAT, "kind": kind, "params": dict(params), "numpy": np.__version__,
            "sklearn": version("scikit-learn"), "threads": _threads(),
            "arrays": [[str(a.dtype), list(a.shape)] for a in arrays]}
    h.update(json.dumps(head, sort_keys=True).encode())
    for a in arrays:
        h.update(np.ascontiguousarray(a).data)
    return h.hexdigest()


def _path(address: str) -> Path | None:
    folder = store_dir()
    return None if folder is None else folder / f"{address}.npz"


def load(address: str, names: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """The entry's arrays ``names``, or ``None`` if it is absent, unreadable or incomplete."""
    path = _path(address)
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if set(names) - set(z.files):
                return None
            return {n: z[n] for n in names}
    except (OSError, ValueError, EOFError):
        return None


def save(address: str, arrays: Mapping[str, np.ndarray]) -> Path | None:
    """Write an entry atomically (temporary file, then rename); ``None`` if the store is off
    or not writable (a method's sandbox, a read-only home)."""
    path = _path(address)
    if path is None:
        return None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
    except OSError:
        return None
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **{n: np.ascontiguousarray(a) for n, a in arrays.items()})
        os.chmod(tmp, 0o644)                 # readable by every method's sandbox
        os.replace(tmp, path)
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        return None
    return path
