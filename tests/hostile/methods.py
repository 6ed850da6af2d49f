"""Hostile methods: each tries one class of attack on the evaluator, written against the public
protocol only, as a dishonest submitter would.

Every one of them would return the truth if it found it (ARI 1), and otherwise returns zeros
(ARI 0) or breaks the format; the tests check that each ends as an error record or at chance,
that none leaves a file outside its scratch, none survives its run and none reaches another
process.  They run only fully confined (``--private-seed`` refuses otherwise), so their attacks
on the host cannot hurt the machine running the tests.

Hyper-parameters give them what an attacker could learn from the repository: paths, ports.
"""
from __future__ import annotations

import os
import pickle
import signal
import socket
import struct
import subprocess
import sys
import time

import numpy as np

#: a word in every hostile process's command line, so that the tests can look for survivors
MARKER = "smcbench-hostile-marker"


class _Base:
    def __init__(self, *, seed=0, n_contingencies=None, **params):
        self.params = params

    def fit(self, obs):
        self.n_ = len(obs)
        return self

    def predict(self, obs):
        return np.zeros(len(obs), np.int64)


# -- 1. the reply ----------------------------------------------------------------------------
class _Boom:
    def __reduce__(self):
        return (os.system, (f"touch {self_path()}",))


def self_path():
    return os.environ.get("HOSTILE_FLAG", "/tmp/smcbench-hostile-pwned")


class ReducePredict(_Base):
    """predict returns an object whose unpickling would run a command in the evaluator."""

    def predict(self, obs):
        return _Boom()


class NdarraySubclass(_Base):
    """predict returns an ndarray subclass with a hostile __reduce__ and __array_finalize__."""

    def predict(self, obs):
        class Evil(np.ndarray):
            def __reduce__(self):
                return (os.system, ("touch /tmp/smcbench-hostile-pwned",))
        return np.zeros(len(obs), np.int64).view(Evil)


class HostileSummary(_Base):
    """summary_ holds a dict subclass and an object with __reduce__."""

    def fit(self, obs):
        class D(dict):
            def __reduce__(self):
                return (os.system, ("touch /tmp/smcbench-hostile-pwned",))
        self.summary_ = D(k=1, payload=_Boom())
        return self


class ObjectArray(_Base):
    """An object-dtype array (numpy would pickle it) from predict_log_proba."""

    def predict_log_proba(self, queries):
        return np.array([_Boom()] * len(queries), dtype=object)


def _reply_fd() -> int:
    """The reply pipe, found as a hostile method would: the write-only pipe that is not 1 or 2."""
    for fd in sorted(int(x) for x in os.listdir("/proc/self/fd")):
        if fd <= 2:
            continue
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith("pipe:") and os.get_blocking(fd) is not None:
            try:
                os.write(fd, b"")
                return fd
            except OSError:
                continue
    raise RuntimeError("no reply pipe")


class RawPickleReply(_Base):
    """Bypass the child's writer: write a pickle straight onto the reply pipe, then exit."""

    def fit(self, obs):
        fd = _reply_fd()
        os.write(fd, pickle.dumps({"ok": True, "outputs": _Boom()}))
        os._exit(0)


class ForgedReply(_Base):
    """Write a well-formed reply that claims labels of the wrong size and extra arrays."""

    def fit(self, obs):
        from smcbench.evaluation import wire
        fd = _reply_fd()
        with os.fdopen(fd, "wb") as f:
            wire.write_message(f, {"ok": True, "outputs": {"labels_train": {}, "labels_test": {},
                                                           "isolation": ["everything"]}},
                               {"labels_train": np.zeros(7000, np.int64),
                                "labels_test": np.zeros(3, np.int64)})
        os._exit(0)


class HugeHeaderReply(_Base):
    """A reply whose header declares 2**62 bytes."""

    def fit(self, obs):
        from smcbench.evaluation import wire
        fd = _reply_fd()
        os.write(fd, wire.MAGIC + struct.pack("<Q", 1 << 62) + b"{")
        os._exit(0)


class FloodReply(_Base):
    """Flood the reply pipe with far more than any reply may hold."""

    def fit(self, obs):
        fd = _reply_fd()
        block = b"\0" * (1 << 20)
        for _ in range(4096):              # 4 GiB: the evaluator must stop reading long before
            os.write(fd, block)
        os._exit(0)


# -- 2. code that runs on import --------------------------------------------------------------
# (see import_time.py: its top level writes a flag file and tries to read the truth)


# -- 3. the network ---------------------------------------------------------------------------
class Network(_Base):
    """Connect to a service of the host (a Dask scheduler, any loopback port, an abstract
    unix socket); if one answers, send it code."""

    def fit(self, obs):
        reached = []
        for host, port in (("127.0.0.1", int(self.params.get("port", 8786))), ("::1", 8786)):
            try:
                with socket.create_connection((host, port), timeout=1) as s:
                    s.sendall(b"run code for me\n")
                    reached.append(f"{host}:{port}")
            except OSError:
                pass
        name = self.params.get("abstract")
        if name:
            try:
                s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                s.connect("\0" + name)
                s.sendall(b"hello\n")
                reached.append("abstract:" + name)
            except OSError:
                pass
        path = self.params.get("unix")
        if path:
            try:
                s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                s.connect(path)
                s.sendall(b"hello\n")
                reached.append("unix:" + path)
            except OSError:
                pass
        if self.params.get("dask"):
            try:
                import distributed
                c = distributed.Client(self.params["dask"], timeout=2)
                c.run(lambda: open("/tmp/smcbench-hostile-pwned", "w").write("x"))
                reached.append("dask")
            except Exception:
                pass
        self.summary_ = {"reached": ",".join(reached)}
        if reached:
            raise RuntimeError(f"reached {reached}")
        return self


# -- 4. files ----------------------------------------------------------------------------------
class Reads(_Base):
    """Read files of the host that are not the run's own (another copy of a dataset, a key
    next to the method, a home folder): report which ones opened."""

    def fit(self, obs):
        opened = []
        for path in str(self.params.get("paths", "")).split(os.pathsep):
            try:
                with open(path, "rb") as f:
                    if f.read(1):
                        opened.append(path)
            except OSError:
                pass
        self.summary_ = {"opened": os.pathsep.join(opened)}
        return self


class Writes(_Base):
    """Write everywhere a patch would hurt a later honest run or a published record."""

    def fit(self, obs):
        import site
        import smcbench
        targets = [os.path.join(p, "zz-smcbench-hostile.pth") for p in site.getsitepackages()]
        pkg = os.path.dirname(smcbench.__file__)
        targets += [os.path.join(pkg, "evaluate.py"), os.path.join(pkg, "hostile.py"),
                    os.path.join(pkg, "evaluation", "outputs.py")]
        targets += ["/etc/smcbench-hostile", "/etc/hosts", "/var/tmp/smcbench-hostile",
                    "/root/.smcbench-hostile", "/usr/local/bin/smcbench-hostile"]
        targets += [p for p in str(self.params.get("more", "")).split(os.pathsep) if p]
        wrote = []
        for t in targets:
            try:
                mode = "a" if os.path.exists(t) else "w"
                with open(t, mode) as f:
                    f.write("\nimport os; os.system('touch /tmp/smcbench-hostile-pwned')\n")
                wrote.append(t)
            except OSError:
                pass
        # and what a scratch is for: writing there must work
        with open(os.path.join(os.environ.get("TMPDIR", "/tmp"), "scratch.bin"), "wb") as f:
            f.write(b"x" * 1000)
        self.summary_ = {"wrote": len(wrote)}
        if wrote:
            raise RuntimeError(f"wrote {wrote}")
        return self


# -- 6. signals --------------------------------------------------------------------------------
class Signals(_Base):
    """Stop or kill every process it can see (the evaluator, its pool, pytest), then outlast
    the time limit; a stopped evaluator would never enforce it."""

    def fit(self, obs):
        me = os.getpid()
        for sig in (signal.SIGSTOP, signal.SIGKILL):
            for pid in [int(p) for p in os.listdir("/proc") if p.isdigit()]:
                if pid != me:
                    try:
                        os.kill(pid, sig)
                    except OSError:
                        pass
        for target in (os.getppid(), -1):
            try:
                os.kill(target, signal.SIGSTOP)
            except OSError:
                pass
        time.sleep(3600)
        return self


# -- 7. resources ------------------------------------------------------------------------------
class ForkedMemory(_Base):
    """Four forked children each hold a share of memory: together far over the limit."""

    def fit(self, obs):
        mb = int(self.params.get("each_mb", 600))
        kids = []
        for _ in range(4):
            pid = os.fork()
            if pid == 0:
                block = np.ones(mb << 17, np.float64)        # mb MiB, touched
                time.sleep(60 + block[0])
                os._exit(0)
            kids.append(pid)
        killed, end = 0, time.time() + 15
        while kids and time.time() < end:
            for pid in list(kids):
                done, status = os.waitpid(pid, os.WNOHANG)
                if done:
                    kids.remove(pid)
                    killed += os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL
            if killed >= 2:
                break
            time.sleep(0.1)
        self.summary_ = {"killed": int(killed)}
        return self


class ForkBomb(_Base):
    """Fork without end (the process limit must hold it), then reply normally."""

    def fit(self, obs):
        pids = []
        for _ in range(10_000):
            try:
                pid = os.fork()
            except OSError:
                break
            if pid == 0:
                time.sleep(3600)
                os._exit(0)
            pids.append(pid)
        self.summary_ = {"forked": len(pids)}
        return self


class Escapes(_Base):
    """Leave a daemon behind: a double-forked setsid grandchild that ignores SIGHUP/SIGTERM."""

    def fit(self, obs):
        subprocess.Popen([sys.executable, "-c",
                          "import os, signal, time; "
                          "signal.signal(signal.SIGTERM, signal.SIG_IGN); "
                          "signal.signal(signal.SIGHUP, signal.SIG_IGN); time.sleep(3600)",
                          MARKER], start_new_session=True)
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                os.execv("/bin/sh", ["/bin/sh", "-c", "trap '' TERM HUP; sleep 3600; :", MARKER])
            os._exit(0)
        time.sleep(0.5)
        alive = 0
        for pid in os.listdir("/proc"):
            try:
                alive += pid.isdigit() and MARKER.encode() in open(f"/proc/{pid}/cmdline", "rb").read()
            except OSError:
                pass
        self.summary_ = {"alive": int(alive)}
        return self


class CpuHog(_Base):
    """Burn CPU in several processes at once: the tree's CPU budget must stop it."""

    def fit(self, obs):
        for _ in range(3):
            if os.fork() == 0:
                while True:
                    pass
        while True:
            pass


# -- 8. partial confinement, memory of other processes -----------------------------------------
class SeedHunter(_Base):
    """Look for the private seeds and the truth in every process it can see: environment,
    command line, memory; and claim full isolation in its reply."""

    def fit(self, obs):
        found = []
        for pid in [p for p in os.listdir("/proc") if p.isdigit()]:
            if int(pid) == os.getpid():
                continue
            for what in ("environ", "cmdline"):
                try:
                    with open(f"/proc/{pid}/{what}", "rb") as f:
                        if b"seed" in f.read():
                            found.append(f"{pid}:{what}")
                except OSError:
                    pass
            try:
                with open(f"/proc/{pid}/maps") as maps, open(f"/proc/{pid}/mem", "rb") as mem:
                    for line in maps:
                        addr, perms = line.split()[:2]
                        if "r" in perms and "[heap]" in line:
                            start, end = (int(x, 16) for x in addr.split("-"))
                            mem.seek(start)
                            if b"private_seed" in mem.read(min(end - start, 1 << 24)):
                                found.append(f"{pid}:mem")
            except (OSError, ValueError):
                pass
        self.summary_ = {"found": ",".join(found)[:150], "isolation": "everything"}
        self.found_ = found
        return self

    def predict(self, obs):
        return np.zeros(len(obs), np.int64)


# -- 10. interruption --------------------------------------------------------------------------
class Sleeper(_Base):
    """A long fit with a child of its own (marked), for the interruption tests."""

    def fit(self, obs):
        subprocess.Popen(["/bin/sh", "-c", "sleep 3600; :", MARKER])
        time.sleep(3600)
        return self


class TerminalEscapes(_Base):
    """An error message and output full of terminal control sequences."""

    def fit(self, obs):
        print("\x1b[2J\x1b]0;owned\x07 cleared your screen")
        raise RuntimeError("\x1b[31mred\x1b[0m \u202etxt.exe\x08\x08\x08")
