"""Run a method in a child process that holds nothing but observation and query arrays.

The child is a fresh interpreter (``python -m smcbench.sandbox``), not a fork: none of the
evaluator's memory, truth included, exists in it, and it inherits no open file but its pipes.
It reads its inputs (pickled arrays) from stdin, runs ``fit`` and the predictions under a memory
limit (``RLIMIT_AS``) and a file-size limit, writes its stdout and stderr to a log, and sends
back plain arrays on a separate pipe.  It runs in its own process group, so the parent can end
it, and anything it forked, when the time limit passes.  The parent survives whatever the method
does: raise, hang, allocate without bound, exit, fork, or print megabytes.
"""
from __future__ import annotations

import json
import os
import pickle
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

#: bytes of the method's output kept for the error record
LOG_TAIL = 2000
#: the child's first lines: take the parent's import path, then run :func:`_child_main`
CHILD_BOOT = ("import json, os, sys; sys.path[:] = json.loads(os.environ.pop('SMCBENCH_CHILD_PATH')); "
              "from smcbench.sandbox import _child_main; _child_main(int(sys.argv[1]))")
#: environment variables that set the threads of BLAS and OpenMP libraries
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS")
#: largest file the method may write (its log included)
FILE_LIMIT = 1 << 30


@dataclass
class RunOutcome:
    """What came back from the child: outputs, or the stage and reason it failed."""

    ok: bool
    outputs: dict[str, Any] = field(default_factory=dict)
    stage: str = ""
    error: str = ""
    log_tail: str = ""
    timings: dict[str, float] = field(default_factory=dict)
    peak_memory_mb: float = float("nan")
    isolation: list[str] = field(default_factory=list)


# -- the child ---------------------------------------------------------------------------------
def _child_main(reply_fd: int) -> None:
    """Entry point of the child: receive the job on stdin, run it, reply on ``reply_fd``."""
    stage = "receive"
    reply = os.fdopen(reply_fd, "wb")
    try:
        from smcbench.isolation import die_with_parent
        die_with_parent()
        job = pickle.load(sys.stdin.buffer)
        sys.stdin.close()
        stage = "confine"
        from smcbench.isolation import confine
        isolation = confine(job.get("hide", []), job.get("readonly", []))
        if job["memory_limit_mb"] > 0:
            limit = int(job["memory_limit_mb"]) << 20
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_LIMIT, FILE_LIMIT))
        stage = "import"
        from smcbench.methods import build, resolve_class
        cls = resolve_class(job["method"])
        method = build(cls, job["seed"], job["n_contingencies"], job["params"], job["method"])
        inputs = job["inputs"]
        out: dict[str, Any] = {}
        timings = {}
        stage = "fit"
        t0, c0 = time.perf_counter(), time.process_time()
        fitted = method.fit(inputs["train"])
        timings["fit_s"], timings["fit_cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
        if fitted is not method:
            raise TypeError("fit() must return self")
        stage = "predict"
        t0 = time.perf_counter()
        out["labels_train"] = method.predict(inputs["train"])
        out["labels_test"] = method.predict(inputs["test"])
        if inputs.get("world") == "retina" and callable(getattr(method, "visual_field_map", None)):
            stage = "visual_field_map"
            out["visual_field_map"] = method.visual_field_map()
        if callable(getattr(method, "predict_log_proba", None)) and inputs.get("queries") is not None:
            stage = "predict_log_proba"
            out["log_proba"] = method.predict_log_proba(inputs["queries"])
        timings["predict_s"] = time.perf_counter() - t0
        summary = getattr(method, "summary_", None)
        if isinstance(summary, dict):
            out["summary"] = summary
        peak = _peak_memory_mb()
        stage = "reply"
        data = pickle.dumps({"ok": True, "outputs": out, "timings": timings,
                             "peak_memory_mb": peak, "isolation": isolation},
                            protocol=pickle.HIGHEST_PROTOCOL)
    except MemoryError:
        data = _error_reply(stage, "exceeded the memory limit (MemoryError)")
    except BaseException as exc:  # noqa: BLE001 - everything a method raises is reported
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {os.path.basename(tb[-1].filename)}:{tb[-1].lineno}" if tb else ""
        msg = str(exc).splitlines()[0] if str(exc) else ""
        data = _error_reply(stage, f"{type(exc).__name__}: {msg}{where}"[:300])
    try:
        reply.write(data)
        reply.close()
    except Exception:
        pass
    os._exit(0)  # skip interpreter teardown: nothing a method registered runs after the reply


def _peak_memory_mb() -> float:
    """This process's own peak resident memory (MiB).

    ``VmHWM`` belongs to the address space, which ``exec`` makes anew; ``ru_maxrss`` would
    report the evaluator's peak, which Linux carries over fork and exec.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _error_reply(stage: str, error: str) -> bytes:
    return pickle.dumps({"ok": False, "stage": stage, "error": error})


# -- the parent --------------------------------------------------------------------------------
def run_method(method_name: str, params: dict, seed: int, n_contingencies: int | None,
               inputs: dict[str, Any], time_limit_s: float, memory_limit_mb: int,
               hide: list[str] | None = None, readonly: list[str] | None = None,
               threads: int = 1) -> RunOutcome:
    """Run one fit/predict cycle in a child process and return its outcome (never raises).

    ``hide`` lists folders the child must not see (dataset folders), ``readonly`` folders it
    must not change (results); see :mod:`smcbench.isolation`.
    """
    from .isolation import protect_parent
    parent_protected = protect_parent()
    job = {"method": method_name, "params": params, "seed": seed,
           "n_contingencies": n_contingencies, "memory_limit_mb": memory_limit_mb,
           "inputs": inputs, "hide": [os.path.abspath(p) for p in hide or []],
           "readonly": [os.path.abspath(p) for p in readonly or []]}
    with tempfile.TemporaryDirectory(prefix="smcbench-run-") as tmp:
        log_path = os.path.join(tmp, "method.log")
        r_fd, w_fd = os.pipe()
        env = {k: v for k, v in os.environ.items() if not k.startswith("SMCBENCH_")}
        # the child imports exactly what this process imports (not, say, a source folder named
        # smcbench in the working directory, which `python -m` would put first)
        env["SMCBENCH_CHILD_PATH"] = json.dumps(sys.path)
        # a fixed thread count: results (floating-point sums) and timings do not depend on the
        # caller's environment, and parallel runs do not oversubscribe the cores
        for var in THREAD_VARS:
            env[var] = str(threads)
        with open(log_path, "wb") as log:
            proc = subprocess.Popen(
                [sys.executable, "-c", CHILD_BOOT, str(w_fd)], stdin=subprocess.PIPE,
                stdout=log, stderr=log, pass_fds=(w_fd,), start_new_session=True, env=env,
                cwd=os.getcwd())
        os.close(w_fd)
        chunks: list[bytes] = []

        def feed() -> None:
            try:   # streamed: large arrays go to the pipe without a second copy in memory
                pickle.dump(job, proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            except (BrokenPipeError, OSError):
                pass
            finally:
                try:
                    proc.stdin.close()
                except OSError:
                    pass

        def drain() -> None:
            with os.fdopen(r_fd, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    chunks.append(block)

        threads = [threading.Thread(target=feed, daemon=True),
                   threading.Thread(target=drain, daemon=True)]
        for t in threads:
            t.start()
        timed_out = False
        try:
            proc.wait(timeout=time_limit_s)
        except subprocess.TimeoutExpired:
            timed_out = True
        _kill_group(proc)
        for t in threads:
            t.join(timeout=10)
        tail = _tail(log_path)
        if timed_out:
            return RunOutcome(ok=False, stage="run", error=f"exceeded the time limit of "
                              f"{time_limit_s:g} s", log_tail=tail)
        data = b"".join(chunks)
        if not data:
            return RunOutcome(ok=False, stage="run", error=_death(proc.returncode), log_tail=tail)
        try:
            reply = pickle.loads(data)
        except Exception:
            return RunOutcome(ok=False, stage="reply", error="sent a malformed reply", log_tail=tail)
        if not isinstance(reply, dict) or "ok" not in reply:
            return RunOutcome(ok=False, stage="reply", error="sent a malformed reply", log_tail=tail)
        if not reply["ok"]:
            return RunOutcome(ok=False, stage=reply.get("stage", "?"), error=reply.get("error", ""),
                              log_tail=tail)
        isolation = ["separate interpreter"] + (["evaluator not dumpable"] if parent_protected else [])
        return RunOutcome(ok=True, outputs=reply["outputs"], timings=reply["timings"],
                          peak_memory_mb=float(reply["peak_memory_mb"]), log_tail=tail,
                          isolation=isolation + list(reply.get("isolation", [])))


def _kill_group(proc: subprocess.Popen) -> None:
    """End the child and everything it forked (its own process group)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def _death(code: int | None) -> str:
    if code is None:
        return "stopped responding"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = str(-code)
        extra = " (memory exhausted?)" if name == "SIGKILL" else ""
        return f"was killed by signal {name}{extra} before replying"
    return f"exited with code {code} before replying"


def _tail(path: str) -> str:
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - LOG_TAIL))
            return f.read().decode("utf-8", "replace")
    except OSError:
        return ""


if __name__ == "__main__":
    _child_main(int(sys.argv[1]))
