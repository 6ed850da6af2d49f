"""The method's side of a run: this runs inside the sandbox, under the method's control.

Started as a fresh interpreter, it first writes one byte on its reply pipe (the evaluator then
observes its confinement), reads the job (observation and query arrays in the declared message
format of :mod:`smcbench.evaluation.wire`), imports and builds the method, fits and predicts,
and writes the outputs back in the same format.  Nothing here is trusted by the evaluator: a
method can replace any of it, so the evaluator bounds and checks every byte of the reply.
"""
from __future__ import annotations

import json
import os
import resource
import sys
import time
import traceback
from typing import Any

import numpy as np

from . import wire

#: largest file the method may write (its scratch is memory, this bounds one file)
FILE_LIMIT = 1 << 30


def _describe(value: Any) -> tuple[dict, np.ndarray | None]:
    """An output as (description, array to send): only plain numeric ndarrays are sent."""
    if not isinstance(value, np.ndarray):
        return {"type": type(value).__name__[:60]}, None
    arr = np.asarray(value)
    desc = {"type": "ndarray", "dtype": str(arr.dtype)[:40], "shape": list(arr.shape)[:8]}
    if arr.dtype.kind not in wire.NUMERIC_KINDS or arr.dtype.fields is not None:
        return desc, None
    return desc, np.ascontiguousarray(arr)


def _summary(method) -> tuple[Any, str | None]:
    summary = getattr(method, "summary_", None)
    if summary is None:
        return None, None
    if not isinstance(summary, dict):
        return None, "summary_ must be a dict of JSON scalars"

    def plain(o):
        if isinstance(o, (np.integer, np.floating, np.bool_)):
            return o.item()
        raise TypeError
    try:
        text = json.dumps(dict(list(summary.items())[:20]), default=plain, allow_nan=True)
        return json.loads(text), None
    except (TypeError, ValueError):
        return None, "summary_ must map names to JSON scalars (int, float, str, bool)"


def main(reply_fd: int) -> None:
    from smcbench.observations import Observations, Queries
    stage = "receive"
    reply = os.fdopen(reply_fd, "wb")
    reply.write(b"\x01")           # started: the evaluator observes the sandbox now
    reply.flush()
    meta: dict[str, Any] = {}
    arrays: dict[str, np.ndarray] = {}
    own: list[str] = []                  # the method's own folders, for the error's frame
    method_name = ""
    try:
        job, data = wire.read_message(sys.stdin.buffer, max_header=1 << 26)
        sys.stdin.close()
        own = [str(p) for p in job.get("keep", [])]
        method_name = str(job.get("name", ""))
        if job.get("self_limits"):           # no cgroup here: per-process limits only
            limit = int(job["memory_limit_mb"]) << 20
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_LIMIT, FILE_LIMIT))
        stage = "import"
        from smcbench.methods import build, resolve_class
        cls = resolve_class(job["target"], display=job["name"])
        method = build(cls, job["seed"], job["n_contingencies"], job["params"], job["name"])

        train, test = (Observations.adopt({c: data[f"{split}.{c}"] for c in
                                           ("t", "episode", "motor", "command", "sensor")},
                                          job["description"]) for split in ("train", "test"))
        queries = None
        if job.get("queries"):
            q = job["queries"]
            queries = Queries(step=data["queries.step"], target=data["queries.target"],
                              n_outcomes=int(q["n_outcomes"]),
                              alphabet={k: data[f"queries.alphabet.{k}"] for k in q["alphabet"]},
                              description=job["description"])
        del data
        outputs: dict[str, Any] = {}
        timings: dict[str, float] = {}
        stage = "fit"
        t0, c0 = time.perf_counter(), time.process_time()
        fitted = method.fit(train)
        timings["fit_s"], timings["fit_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
        if fitted is not method:
            raise TypeError("fit() must return self")
        stage = "predict"
        t0 = time.perf_counter()
        outputs["labels_train"] = method.predict(train)
        outputs["labels_test"] = method.predict(test)
        if job.get("want_map") and callable(getattr(method, "visual_field_map", None)):
            stage = "visual_field_map"
            outputs["visual_field_map"] = method.visual_field_map()
        if job.get("want_pixel_map") and callable(getattr(method, "pixel_map", None)):
            stage = "pixel_map"
            outputs["pixel_map"] = method.pixel_map()
        if queries is not None and callable(getattr(method, "predict_log_proba", None)):
            stage = "predict_log_proba"
            outputs["log_proba"] = method.predict_log_proba(queries)
        timings["predict_s"] = time.perf_counter() - t0
        summary, summary_error = _summary(method)
        stage = "reply"
        described = {}
        for name, value in outputs.items():
            described[name], arr = _describe(value)
            if arr is not None:
                arrays[name] = arr
        meta = {"ok": True, "outputs": described, "timings": timings, "summary": summary,
                "summary_error": summary_error}
    except MemoryError:
        meta, arrays = {"ok": False, "stage": stage,
                        "error": "exceeded the memory limit (MemoryError)"}, {}
    except BaseException as exc:  # noqa: BLE001 - everything a method raises is reported
        meta, arrays = {"ok": False, "stage": stage, **_error(exc, own, method_name)}, {}
    try:
        wire.write_message(reply, meta, arrays)
        reply.close()
    except Exception:
        pass
    os._exit(0)  # skip interpreter teardown: nothing a method registered runs after the reply


def _error(exc: BaseException, own: list[str], name: str = "") -> dict[str, str]:
    """The error as one line naming the last frame in the method's own folders (``own``, by its
    full path; else the innermost frame, e.g. a line of a library, by its last two path parts),
    and the whole traceback.  smcbench's own errors about the method (a constructor that
    rejects the protocol's arguments) are their message alone: the evaluator names the method."""
    full = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    msg = str(exc).splitlines()[0] if str(exc) else ""
    if type(exc).__name__ == "MethodError":
        prefix = f"method {name!r}: "
        return {"error": (msg[len(prefix):] if msg.startswith(prefix) else msg)[:300],
                "traceback": full[-4000:]}
    tb = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in tb if any(f.filename.startswith(d.rstrip("/") + "/") for d in own)]
    frame = (mine or tb)[-1] if tb else None
    if frame is None:
        where = ""
    elif mine:
        where = f" at {frame.filename}:{frame.lineno}"
    else:
        where = f" at {os.sep.join(frame.filename.split(os.sep)[-2:])}:{frame.lineno}"
    return {"error": f"{type(exc).__name__}: {msg}{where}"[:300], "traceback": full[-4000:]}


BOOT = ("import json, os, sys; sys.path[:] = json.loads(os.environ.pop('SMCBENCH_CHILD_PATH')); "
        "from smcbench.evaluation.child import main; main(int(sys.argv[1]))")
