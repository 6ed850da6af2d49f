"""Run a method's process tree confined, and bring back at most a bounded reply.

The evaluator's side of a run.  It starts the method's interpreter
(:mod:`smcbench.evaluation.child`) under bubblewrap in a cgroup of its own
(:mod:`smcbench.evaluation.confinement`), waits for it to start, observes its confinement from
``/proc``, sends the job, and reads the reply pipe up to a size fixed in advance.  The time limit
(wall clock) and the CPU-time budget of the whole tree are watched from here; when the run ends,
for whatever reason, every process of the tree is killed and the cgroup removed.  Nothing the
method sends is interpreted here: the reply comes back as bytes, to be parsed by the declared
output format.  The method's stdout and stderr are read as they come and only their last bytes
kept; nothing is written to disk.
"""
from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import confinement as cf
from . import wire
from .child import BOOT

#: bytes of the method's output kept for the error record
LOG_TAIL = 4000
#: environment variables that set the threads of BLAS and OpenMP libraries
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS")
#: seconds the method's interpreter may take to start (before its own time limit starts)
START_TIMEOUT_S = 60.0
#: seconds between two looks at the tree's CPU time
POLL_S = 0.05
#: set by :func:`stop_all`: every run in progress in this process ends at once
_stop = threading.Event()


def stop_all() -> None:
    """End every run in progress in this process now (Ctrl-C): each kills its method's tree
    and returns as interrupted; runs started later go on (:func:`resume`)."""
    _stop.set()


def resume() -> None:
    _stop.clear()


class Interrupted(Exception):
    """A run ended by :func:`stop_all`: no record is made of it."""


@dataclass
class Limits:
    """What a run may use: wall time, CPU time and memory of the whole tree, processes."""

    time_s: float
    memory_mb: int
    cpu_s: float | None = None
    processes: int = 256
    threads: int = 1


@dataclass
class RunOutcome:
    """What the sandbox saw: the reply's bytes (unparsed) or why there is none."""

    ok: bool
    reply: bytes = b""
    stage: str = ""
    error: str = ""
    log_tail: str = ""
    wall_s: float | None = None
    cpu_s: float | None = None
    peak_memory_mb: float | None = None
    isolation: list[str] = field(default_factory=list)


class _Tail:
    """Keep the last ``size`` bytes of a pipe, reading it to its end in a thread."""

    def __init__(self, fd: int, size: int):
        self.fd, self.size, self.data = fd, size, b""
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        with os.fdopen(self.fd, "rb", buffering=0) as f:
            while True:
                block = f.read(1 << 16)
                if not block:
                    return
                self.data = (self.data + block)[-self.size:]

    def text(self) -> str:
        from .outputs import printable
        self.thread.join(timeout=5)
        return printable(self.data.decode("utf-8", "replace"), keep_newlines=True)


class _Bounded:
    """Read a pipe to its end, but never more than ``limit`` bytes (then stop reading)."""

    def __init__(self, f, limit: int):
        self.f, self.limit = f, limit
        self.chunks: list[bytes] = []
        self.size, self.overflow = 0, False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            while True:
                block = self.f.read(min(1 << 20, self.limit + 1 - self.size))
                if not block:
                    return
                self.chunks.append(block)
                self.size += len(block)
                if self.size > self.limit:
                    self.overflow = True
                    return
        except (OSError, ValueError):
            return
        finally:
            try:
                self.f.close()
            except OSError:
                pass

    def result(self) -> bytes:
        self.thread.join(timeout=10)
        return b"".join(self.chunks)


def child_path() -> list[str]:
    """This interpreter's import path, absolute: the child imports exactly what we import."""
    return [os.path.abspath(p) if p else os.getcwd() for p in sys.path]


def package_dirs() -> list[str]:
    """Where smcbench's packages live (an editable install maps them outside the import path)."""
    out = []
    for name in ("smcbench", "smcbench.baselines", "smcbench.specs"):
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            continue
        if spec is not None and spec.submodule_search_locations:
            out += [os.path.abspath(p) for p in spec.submodule_search_locations]
    return out


def precomputed_env() -> str:
    from .. import precomputed
    return precomputed.ENV


def _env(threads: int) -> dict[str, str]:
    from .. import precomputed
    store = precomputed.store_dir()           # read-only inside: the evaluator alone writes it
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": "/tmp", "TMPDIR": "/tmp",
           "LANG": "C.UTF-8", "PYTHONHASHSEED": "0", "PYTHONDONTWRITEBYTECODE": "1",
           "SMCBENCH_CHILD_PATH": json.dumps(child_path()),
           precomputed.ENV: str(store) if store is not None else ""}
    for var in THREAD_VARS:
        env[var] = str(threads)
    return env


def _fail(stage: str, error: str, **kw) -> RunOutcome:
    return RunOutcome(ok=False, stage=stage, error=error, **kw)


def run_method(job: dict[str, Any], arrays: dict[str, np.ndarray], limits: Limits, *,
               hide: list[str] | None = None, max_reply_bytes: int,
               require_full: bool = False) -> RunOutcome:
    """Run one job in a confined child; return its outcome (never raises for what it does).

    ``hide`` lists folders the method must not see (dataset folders, key folders).  With
    ``require_full`` the run is refused unless every step of full confinement is observed.
    """
    hide = sorted({os.path.abspath(p) for p in hide or [] if os.path.exists(p)})
    bwrap = cf.bwrap_path()
    cpu_limit = limits.cpu_s if limits.cpu_s is not None else 2.0 * limits.time_s
    try:
        cgroup: cf.Cgroup | None = cf.Cgroup.create(
            cf.TreeLimits(int(limits.memory_mb), int(limits.processes), float(cpu_limit)))
    except cf.ConfinementError as exc:
        if require_full:
            return _fail("confine", f"full confinement is required but missing: tree-wide limits ({exc})")
        cgroup = None
    if require_full and bwrap is None:
        if cgroup is not None:
            cgroup.remove()
        return _fail("confine", "full confinement is required but missing: bubblewrap (bwrap)")
    env = _env(limits.threads)
    reply_r, reply_w = os.pipe()
    log_r, log_w = os.pipe()
    info_r = info_w = None
    command = [sys.executable, "-c", BOOT, str(reply_w)]
    job = dict(job, self_limits=cgroup is None, memory_limit_mb=int(limits.memory_mb))
    if bwrap is not None:
        info_r, info_w = os.pipe()
        scratch = max(64 << 20, int(limits.memory_mb) << 20)
        keep = [sys.prefix, sys.base_prefix, os.path.dirname(sys.executable), *package_dirs(),
                *child_path(), *job.get("keep", [])]
        if env[precomputed_env()]:
            keep.append(env[precomputed_env()])
        argv = cf.bwrap_argv(bwrap, command, hide=hide, cwd=os.getcwd(), env=env, info_fd=info_w,
                             scratch_bytes=scratch, keep=keep)
        popen_env = {"PATH": env["PATH"]}
    else:
        argv, popen_env = command, env
    if cgroup is not None:
        argv = cf.join_cgroup_argv(cgroup) + argv
    fds = tuple(fd for fd in (reply_w, info_w) if fd is not None)
    try:
        proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=log_w, stderr=log_w,
                                pass_fds=fds, start_new_session=True, env=popen_env,
                                cwd=os.getcwd())
    except OSError as exc:
        for fd in (reply_r, reply_w, log_r, log_w, info_r, info_w):
            if fd is not None:
                os.close(fd)
        if cgroup is not None:
            cgroup.remove()
        return _fail("start", f"could not start the method's process ({exc.strerror})")
    for fd in (reply_w, log_w, info_w):
        if fd is not None:
            os.close(fd)
    tail = _Tail(log_r, LOG_TAIL)
    reply_file = os.fdopen(reply_r, "rb", buffering=0)
    try:
        return _supervise(proc, reply_file, info_r, tail, cgroup, job, arrays, limits, cpu_limit,
                          hide, max_reply_bytes, require_full, bwrap is not None)
    finally:
        _end(proc, cgroup)
        if info_r is not None:
            try:
                os.close(info_r)
            except OSError:
                pass
        if cgroup is not None:
            cgroup.remove()


def _supervise(proc, reply_file, info_r, tail: _Tail, cgroup, job, arrays, limits: Limits,
               cpu_limit: float, hide, max_reply_bytes: int, require_full: bool,
               sandboxed: bool) -> RunOutcome:
    started = False
    end = time.monotonic() + START_TIMEOUT_S
    while not _stop.is_set() and time.monotonic() < end:
        if cf.wait_readable(reply_file.fileno(), 0.1):
            started = reply_file.read(1) == b"\x01"
            break
    if _stop.is_set():
        _end(proc, cgroup)
        raise Interrupted("interrupted")
    if not started:
        _end(proc, cgroup)
        return _fail("start", "the method's interpreter did not start", log_tail=tail.text())
    isolation = ["separate interpreter"]
    if sandboxed:
        info = cf.read_info(info_r, 10.0)
        if info is not None:
            isolation += cf.observe_sandbox(info["child-pid"], cgroup, hide)
    elif cgroup is not None and cgroup.contains(proc.pid):
        lim = cgroup.limits
        isolation.append(f"tree-wide limits (memory {lim.memory_mb} MiB, {lim.processes} "
                         f"processes, CPU {lim.cpu_s:g} s)")
    lacking = cf.missing(isolation)
    if require_full and lacking:
        _end(proc, cgroup)
        return _fail("confine", f"full confinement is required but not in effect: "
                     f"{', '.join(lacking)}", isolation=isolation)

    def feed() -> None:
        try:
            wire.write_message(proc.stdin, job, arrays)
        except (BrokenPipeError, OSError, ValueError):
            pass
        finally:
            try:
                proc.stdin.close()
            except OSError:
                pass
    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    reader = _Bounded(reply_file, max_reply_bytes)
    t0 = time.monotonic()
    why = None
    while proc.poll() is None:
        if _stop.is_set():
            _end(proc, cgroup)
            raise Interrupted("interrupted")
        if time.monotonic() - t0 > limits.time_s:
            why = ("run", f"exceeded the time limit of {limits.time_s:g} s")
        elif cgroup is not None and cgroup.cpu_seconds() > cpu_limit:
            why = ("run", f"exceeded the CPU-time limit of {cpu_limit:g} s (whole process tree)")
        elif reader.overflow:
            why = ("reply", f"sent a reply larger than the limit of {max_reply_bytes} bytes")
        if why:
            break
        time.sleep(POLL_S)
    wall = time.monotonic() - t0
    _end(proc, cgroup)
    data = reader.result()
    common = dict(log_tail=tail.text(), wall_s=wall, isolation=isolation,
                  cpu_s=cgroup.cpu_seconds() if cgroup is not None else None,
                  peak_memory_mb=cgroup.peak_mb() if cgroup is not None else None)
    if why is None and reader.overflow:
        why = ("reply", f"sent a reply larger than the limit of {max_reply_bytes} bytes")
    if why is None and not data:
        oom = cgroup is not None and cgroup.out_of_memory()
        if oom:
            why = ("run", f"exceeded the memory limit of {limits.memory_mb} MiB (whole process tree)")
        else:
            why = ("run", _death(proc.returncode, cgroup))
    if why is not None:
        return _fail(why[0], why[1], **common)
    return RunOutcome(ok=True, reply=data, **common)


def _end(proc: subprocess.Popen, cgroup) -> None:
    """Kill the child and its whole tree (its session, its PID namespace, its cgroup)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    if cgroup is not None:
        cgroup.kill()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        pass


def _death(code: int | None, cgroup) -> str:
    refused = cgroup.processes_refused() if cgroup is not None else 0
    extra = f" ({refused} fork(s) refused at the process limit)" if refused else ""
    if code is None:
        return "stopped responding"
    if code < 0 or code > 128:
        num = -code if code < 0 else code - 128
        try:
            name = signal.Signals(num).name
        except ValueError:
            name = str(num)
        return f"was killed by signal {name} before replying{extra}"
    return f"exited with code {code} before replying{extra}"
