"""Confine a method's process tree, and observe from outside what confinement took effect.

A method runs under bubblewrap (``bwrap``, from the system's packages) in namespaces of its
own: PID (it sees and can signal only its own tree; when the sandbox's first process dies the
kernel ends every process in it), network (no interface but its own loopback: no scheduler, no
service of the host), mount (a fresh empty root in which only the system folders, the
interpreter, its import path and the method's own folder are bound, read-only, so that no other
file of the host -- another copy of a dataset, a home folder, a service's socket anywhere --
exists inside; the dataset and key folders covered by empty tmpfs, a key file by an empty file,
``/tmp`` a private tmpfs that is its scratch and vanishes with it),
user (nested user namespaces disabled, every capability dropped), IPC and UTS.  A cgroup created
for the run (v1 ``memory``/``pids``/``cpuacct`` hierarchies, or cgroup v2) holds the tree to one
memory limit, one process count and one CPU-time budget, whatever it forks, and measures the
tree's peak memory.

The evaluator does not trust the method to say what confinement it is under: :func:`observe`
reads the sandbox's first process from ``/proc`` (its namespaces against the evaluator's, its
capabilities, its cgroups, the mounts it sees) and returns what it finds.  :func:`probe` tells
whether full confinement is possible here, and what is missing if it is not.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import itertools
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

#: environment variable naming the bwrap executable ("" or a missing path: no bubblewrap)
BWRAP_ENV = "SMCBENCH_BWRAP"
#: environment variable that disables cgroups (tests of a platform without them)
NO_CGROUP_ENV = "SMCBENCH_NO_CGROUPS"
#: what full confinement consists of, as :func:`observe` names it
FULL = ("pid namespace", "network namespace", "mount namespace", "user namespace",
        "read-only filesystem, private scratch", "host filesystem allow-listed",
        "no capabilities", "no_new_privs", "tree-wide limits")
#: the host folders a method's interpreter needs besides its own paths (symlinks stay symlinks)
SYSTEM_PATHS = ("/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32", "/etc", "/sys")
#: device nodes bubblewrap binds writable into its fresh /dev (writing to them changes nothing)
DEVICE_NODES = {"/null", "/zero", "/full", "/random", "/urandom", "/tty"}
#: file systems a sandbox mounts fresh, private to it
PRIVATE_FS = {"tmpfs", "proc", "devpts", "mqueue"}

PR_SET_PDEATHSIG, PR_SET_DUMPABLE = 1, 4
_counter = itertools.count()


class ConfinementError(RuntimeError):
    """Full confinement was required but a step of it is missing; the text names the step."""


# -- the evaluator's own hardening ---------------------------------------------------------------
def _libc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    except OSError:
        return None


def protect_self() -> bool:
    """Make this process non-dumpable: its memory and open files unreadable through /proc by
    processes without ``CAP_SYS_PTRACE`` (called as the evaluator starts)."""
    libc = _libc()
    return bool(libc) and libc.prctl(PR_SET_DUMPABLE, 0, 0, 0, 0) == 0


def die_with_parent() -> bool:
    """Have the kernel SIGKILL this process when the process that started it dies."""
    libc = _libc()
    parent = os.getppid()
    ok = bool(libc) and libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    if os.getppid() != parent:      # the parent died before the request took effect
        os._exit(1)
    return ok


# -- /proc/*/mountinfo -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Mount:
    id: int
    parent: int
    dev: str
    root: str
    point: str
    options: frozenset
    fstype: str


def _unescape(s: str) -> str:
    return s.replace("\\040", " ").replace("\\011", "\t").replace("\\012", "\n").replace("\\134", "\\")


def read_mounts(pid: int | str = "self") -> list[Mount]:
    out = []
    with open(f"/proc/{pid}/mountinfo") as f:
        for line in f:
            left, _, right = line.partition(" - ")
            a, b = left.split(), right.split()
            out.append(Mount(int(a[0]), int(a[1]), a[2], _unescape(a[3]), _unescape(a[4]),
                             frozenset(a[5].split(",")), b[0] if b else ""))
    return out


def _within(path: str, top: str) -> bool:
    return top == "/" or path == top or path.startswith(top.rstrip("/") + "/")


def visible_mounts(mounts: list[Mount]) -> list[Mount]:
    """The mounts a process can reach: one mounted later at its path or above it, and not
    beneath it in the tree, covers it."""
    by_id = {m.id: m for m in mounts}

    def ancestors(m: Mount) -> set[int]:
        seen, cur = set(), m
        while cur.parent in by_id and cur.parent not in seen:
            seen.add(cur.parent)
            cur = by_id[cur.parent]
        return seen

    out = []
    for m in mounts:
        up = ancestors(m)
        covered = any(n.id > m.id and n.id not in up and _within(m.point, n.point) for n in mounts)
        if not covered:
            out.append(m)
    return out


# -- cgroups ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TreeLimits:
    """Limits for a method's whole process tree."""

    memory_mb: int
    processes: int
    cpu_s: float


def _cgroup_mounts() -> dict[str, str]:
    """Controller (v1) or "unified" (v2) -> mount point."""
    out: dict[str, str] = {}
    with open("/proc/self/mountinfo") as f:
        for line in f:
            left, _, right = line.partition(" - ")
            b = right.split()
            if not b:
                continue
            point = _unescape(left.split()[4])
            if b[0] == "cgroup2":
                out.setdefault("unified", point)
            elif b[0] == "cgroup":
                for opt in b[2].split(","):
                    if opt in ("memory", "pids", "cpuacct"):
                        out.setdefault(opt, point)
    return out


def _own_paths() -> dict[str, str]:
    """Controller (v1) or "unified" -> this process's cgroup path."""
    out: dict[str, str] = {}
    with open("/proc/self/cgroup") as f:
        for line in f:
            _, ctl, path = line.rstrip("\n").split(":", 2)
            if not ctl:
                out["unified"] = path
            for c in ctl.split(","):
                out[c] = path
    return out


class Cgroup:
    """A cgroup made for one run: its limits cover every process in it, however forked."""

    def __init__(self, dirs: dict[str, Path], version: int, limits: TreeLimits):
        self.dirs, self.version, self.limits = dirs, version, limits

    @classmethod
    def create(cls, limits: TreeLimits) -> "Cgroup":
        """Make the run's cgroup(s) under this process's own; :class:`ConfinementError` if not."""
        if os.environ.get(NO_CGROUP_ENV):
            raise ConfinementError(f"cgroups disabled by {NO_CGROUP_ENV}")
        try:
            mounts, own = _cgroup_mounts(), _own_paths()
        except OSError as exc:
            raise ConfinementError(f"cannot read this process's cgroups ({exc.strerror})") from None
        name = f"smcbench-{os.getpid()}-{next(_counter)}"
        made: dict[str, Path] = {}
        try:
            if all(c in mounts and c in own for c in ("memory", "pids", "cpuacct")):
                for c in ("memory", "pids", "cpuacct"):
                    d = Path(mounts[c]) / own[c].lstrip("/") / name
                    d.mkdir()
                    made[c] = d
                mem = limits.memory_mb << 20
                (made["memory"] / "memory.limit_in_bytes").write_text(str(mem))
                swap = made["memory"] / "memory.memsw.limit_in_bytes"
                if swap.exists():
                    swap.write_text(str(mem))
                (made["pids"] / "pids.max").write_text(str(limits.processes))
                return cls(made, 1, limits)
            if "unified" in mounts and "unified" in own:
                d = Path(mounts["unified"]) / own["unified"].lstrip("/") / name
                d.mkdir()
                made["unified"] = d
                for f, v in (("memory.max", limits.memory_mb << 20), ("memory.swap.max", 0),
                             ("pids.max", limits.processes)):
                    if not (d / f).exists():
                        if f == "memory.swap.max":
                            continue
                        raise ConfinementError(f"cgroup v2 controller for {f} is not enabled "
                                               f"in {d.parent}")
                    (d / f).write_text(str(v))
                return cls(made, 2, limits)
        except ConfinementError:
            cls(made, 1, limits).remove()
            raise
        except OSError as exc:
            cls(made, 1, limits).remove()
            raise ConfinementError(f"cannot create a cgroup ({exc.strerror})") from None
        raise ConfinementError("no cgroup hierarchy with memory and pids controllers")

    @property
    def procs_files(self) -> list[str]:
        return [str(d / "cgroup.procs") for d in self.dirs.values()]

    def _read(self, ctl: str, name: str) -> str | None:
        try:
            return (self.dirs[ctl] / name).read_text()
        except (OSError, KeyError):
            return None

    def cpu_seconds(self) -> float:
        if self.version == 1:
            v = self._read("cpuacct", "cpuacct.usage")
            return int(v) / 1e9 if v else 0.0
        for line in (self._read("unified", "cpu.stat") or "").splitlines():
            if line.startswith("usage_usec"):
                return int(line.split()[1]) / 1e6
        return 0.0

    def peak_mb(self) -> float | None:
        v = (self._read("memory", "memory.max_usage_in_bytes") if self.version == 1
             else self._read("unified", "memory.peak"))
        return int(v) / 2**20 if v else None

    def out_of_memory(self) -> bool:
        if self.version == 1:
            text = self._read("memory", "memory.oom_control") or ""
            kills = [int(x.split()[1]) for x in text.splitlines() if x.startswith("oom_kill ")]
            fails = self._read("memory", "memory.failcnt")
            return bool(kills and kills[0] > 0) or bool(fails and int(fails) > 0 and not kills)
        text = self._read("unified", "memory.events") or ""
        return any(x.startswith("oom_kill ") and int(x.split()[1]) > 0 for x in text.splitlines())

    def processes_refused(self) -> int:
        ctl = "pids" if self.version == 1 else "unified"
        for line in (self._read(ctl, "pids.events") or "").splitlines():
            if line.startswith("max "):
                return int(line.split()[1])
        return 0

    def members(self) -> list[int]:
        pids: set[int] = set()
        for f in self.procs_files:
            try:
                pids.update(int(x) for x in Path(f).read_text().split())
            except OSError:
                pass
        return sorted(pids)

    def contains(self, pid: int) -> bool:
        try:
            text = Path(f"/proc/{pid}/cgroup").read_text()
        except OSError:
            return False
        own = {}
        for line in text.splitlines():
            _, ctl, path = line.split(":", 2)
            for c in (ctl.split(",") if ctl else ["unified"]):
                own[c] = path
        return all(own.get(c, "").rstrip("/").endswith("/" + d.name) for c, d in self.dirs.items())

    def kill(self, timeout: float = 10.0) -> bool:
        """SIGKILL every process in the cgroup until none is left; True if it emptied."""
        if self.version == 2 and (self.dirs["unified"] / "cgroup.kill").exists():
            try:
                (self.dirs["unified"] / "cgroup.kill").write_text("1")
            except OSError:
                pass
        end = time.monotonic() + timeout
        while True:
            pids = self.members()
            if not pids:
                return True
            if time.monotonic() > end:
                return False
            for pid in pids:
                try:
                    os.kill(pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
            time.sleep(0.01)

    def remove(self) -> None:
        for d in self.dirs.values():
            for _ in range(50):
                try:
                    d.rmdir()
                    break
                except FileNotFoundError:
                    break
                except OSError:
                    time.sleep(0.02)


def remove_stale_cgroups() -> int:
    """Remove empty run cgroups left by evaluators that were killed (SIGKILL skips cleanup)."""
    n = 0
    try:
        mounts, own = _cgroup_mounts(), _own_paths()
    except OSError:
        return 0
    for ctl in ("memory", "pids", "cpuacct", "unified"):
        if ctl not in mounts or ctl not in own:
            continue
        base = Path(mounts[ctl]) / own[ctl].lstrip("/")
        for d in base.glob("smcbench-*-*"):
            try:
                pid = int(d.name.split("-")[1])
            except (IndexError, ValueError):
                continue
            if pid != os.getpid() and not Path(f"/proc/{pid}").exists():
                try:
                    procs = (d / "cgroup.procs").read_text().split()
                    for p in procs:
                        os.kill(int(p), signal.SIGKILL)
                    d.rmdir()
                    n += 1
                except OSError:
                    pass
    return n


# -- bubblewrap -------------------------------------------------------------------------------------
def bwrap_path() -> str | None:
    """The bubblewrap executable, or None where there is none."""
    given = os.environ.get(BWRAP_ENV)
    if given is not None:
        return given if given and os.access(given, os.X_OK) else None
    return shutil.which("bwrap")


def bwrap_argv(bwrap: str, command: list[str], *, hide: list[str], cwd: str, env: dict[str, str],
               info_fd: int, scratch_bytes: int, keep: list[str] = ()) -> list[str]:
    """The bubblewrap command line that runs ``command`` fully confined.

    The root is a fresh, empty, read-only tmpfs: only :data:`SYSTEM_PATHS` and the paths in
    ``keep`` (the interpreter, its import path, the method's folder) are bound into it,
    read-only, so nothing else of the host exists inside -- neither another folder of the user
    nor a service's socket, wherever it lies.  ``/tmp`` is the method's private scratch.  Each
    path of ``hide`` is covered: a folder by an empty tmpfs, a file by an empty file.
    """
    argv = [bwrap, "--unshare-all", "--unshare-user", "--disable-userns", "--cap-drop", "ALL",
            "--die-with-parent", "--new-session", "--hostname", "smcbench-method",
            "--dev", "/dev", "--proc", "/proc"]
    shown = []
    for p in SYSTEM_PATHS:
        if os.path.islink(p):
            argv += ["--symlink", os.readlink(p), p]
        elif os.path.isdir(p):
            argv += ["--ro-bind", p, p]
            shown.append(p)
    argv += ["--size", str(scratch_bytes), "--tmpfs", "/tmp"]
    for p in sorted({os.path.realpath(k) for k in keep if k}, key=lambda q: (q.count("/"), q)):
        if os.path.exists(p) and not any(_within(p, v) for v in shown):
            argv += ["--ro-bind", p, p]
            shown.append(p)
    hidden = []
    for p in sorted({os.path.realpath(h) for h in hide if h}):
        if os.path.isdir(p):
            argv += ["--tmpfs", p]
            hidden.append(p)
        elif os.path.isfile(p) and any(_within(p, v) for v in shown):
            argv += ["--ro-bind", "/dev/null", p]
            hidden.append(p)
    real_cwd = os.path.realpath(cwd)
    inside = (real_cwd if os.path.isdir(real_cwd) and any(_within(real_cwd, v) for v in shown)
              and not any(_within(real_cwd, h) for h in hidden) else "/tmp")
    argv += ["--remount-ro", "/", "--chdir", inside, "--clearenv"]
    for k, v in sorted(env.items()):
        argv += ["--setenv", k, v]
    return argv + ["--info-fd", str(info_fd), "--", *command]


def sandbox_processes(init_pid: int) -> list[int]:
    """The sandbox's first process (bubblewrap's init, pid 1 inside) and its children."""
    out = [init_pid]
    try:
        for task in os.listdir(f"/proc/{init_pid}/task"):
            out += [int(x) for x in Path(f"/proc/{init_pid}/task/{task}/children").read_text().split()]
    except OSError:
        pass
    return out


def observe_sandbox(init_pid: int, cgroup: Cgroup | None, hidden: list[str]) -> list[str]:
    """The confinement every process of a started sandbox is under (what they all share)."""
    per = [observe(pid, cgroup, hidden) for pid in sandbox_processes(init_pid)]
    return [s for s in per[0] if all(s in p for p in per[1:])]


def _covered(path: str, seen: list[Mount], host: set[str]) -> bool:
    """Whether the host's ``path`` is out of reach: the innermost mount that holds it is a
    private file system of the sandbox's own, or an empty file bound over it."""
    holding = [m for m in seen if _within(path, m.point)]
    if not holding:
        return False
    m = max(holding, key=lambda m: (len(m.point), m.id))
    return (m.fstype in PRIVATE_FS and m.dev not in host) or (m.point == path and m.root == "/null")


def observe(pid: int, cgroup: Cgroup | None, hidden: list[str]) -> list[str]:
    """What confinement the process ``pid`` is under, read from ``/proc`` (never from it)."""
    steps = []
    for ns in ("pid", "net", "mnt", "user", "ipc"):
        try:
            if os.readlink(f"/proc/{pid}/ns/{ns}") != os.readlink(f"/proc/self/ns/{ns}"):
                steps.append({"mnt": "mount", "net": "network"}.get(ns, ns) + " namespace")
        except OSError:
            pass
    try:
        mounts = read_mounts(pid)
        host = {m.dev for m in read_mounts("self")}
        seen = visible_mounts(mounts)
        root = [m for m in seen if m.point == "/"]
        host_writable = [m for m in seen if "rw" in m.options and m.dev in host
                         and not (m.root in DEVICE_NODES and m.point == "/dev" + m.root)]
        if root and "ro" in root[-1].options and not host_writable:
            steps.append("read-only filesystem, private scratch")
        if root and root[-1].fstype in PRIVATE_FS and root[-1].dev not in host:
            steps.append("host filesystem allow-listed")
        n_hidden = sum(1 for p in hidden if _covered(p, seen, host))
        if hidden and n_hidden == len(hidden):
            steps.append(f"hidden: {n_hidden} path(s)")
    except OSError:
        pass
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
        if all(int(fields.get(k, "1").strip(), 16) == 0 for k in ("CapEff", "CapPrm", "CapBnd")):
            steps.append("no capabilities")
        if fields.get("NoNewPrivs", "").strip() == "1":
            steps.append("no_new_privs")
    except (OSError, ValueError):
        pass
    if cgroup is not None and cgroup.contains(pid):
        lim = cgroup.limits
        steps.append(f"tree-wide limits (memory {lim.memory_mb} MiB, {lim.processes} processes, "
                     f"CPU {lim.cpu_s:g} s)")
    return steps


def missing(steps: list[str]) -> list[str]:
    """The steps of full confinement that ``steps`` lacks."""
    return [s for s in FULL if not any(x.startswith(s) for x in steps)]


_probe_cache: dict[tuple, list[str]] = {}


def probe() -> list[str]:
    """The steps of full confinement this machine cannot give (empty: full confinement works).

    Runs one tiny sandbox in a cgroup and observes it; the answer is cached per process.
    """
    key = (os.environ.get(BWRAP_ENV), os.environ.get(NO_CGROUP_ENV))
    if key in _probe_cache:
        return _probe_cache[key]
    bwrap = bwrap_path()
    lacking: list[str] = []
    if bwrap is None:
        lacking.append(f"bubblewrap (bwrap) not found{' at ' + key[0] if key[0] else ''}: "
                       f"install the system package 'bubblewrap'")
    try:
        cg = Cgroup.create(TreeLimits(256, 16, 10))
    except ConfinementError as exc:
        cg = None
        lacking.append(f"tree-wide limits: {exc}")
    if bwrap is not None:
        r, w = os.pipe()
        ready_r, ready_w = os.pipe()
        argv = bwrap_argv(bwrap, ["sh", "-c", f"echo > /proc/self/fd/{ready_w}; read x"], hide=[],
                          cwd="/", env={"PATH": "/usr/bin:/bin"}, info_fd=w, scratch_bytes=1 << 20)
        if cg is not None:
            argv = join_cgroup_argv(cg) + argv
        try:
            proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE, pass_fds=(w, ready_w),
                                    start_new_session=True)
        except OSError as exc:
            proc = None
            lacking.append(f"bubblewrap does not start ({exc.strerror})")
        os.close(w)
        os.close(ready_w)
        if proc is not None:
            info = _read_info(r, 10.0)
            if info is not None and not wait_readable(ready_r, 10.0):
                info = None
            if info is None:
                err = proc.stderr.read(300).decode("utf-8", "replace").strip() if proc.poll() is not None else ""
                lacking.append(f"bubblewrap cannot make its namespaces here ({err or 'no answer'})")
                seen = []
            else:
                seen = observe_sandbox(info["child-pid"], cg, [])
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except OSError:
                pass
            proc.wait()
            if info is not None:
                lacking += [s for s in missing(seen) if not (cg is None and s == "tree-wide limits")]
        os.close(r)
        os.close(ready_r)
    if cg is not None:
        cg.kill()
        cg.remove()
    _probe_cache[key] = lacking
    return lacking


def join_cgroup_argv(cgroup: Cgroup) -> list[str]:
    """A shell prefix that moves itself into the run's cgroups, then execs the rest."""
    script = 'while [ "$1" != -- ]; do echo $$ > "$1" || exit 97; shift; done; shift; exec "$@"'
    return ["/bin/sh", "-c", script, "sh", *cgroup.procs_files, "--"]


def _read_info(fd: int, timeout: float) -> dict | None:
    """bubblewrap's --info-fd JSON (child pid, namespaces), or None if it did not come."""
    import json
    import select
    data, end = b"", time.monotonic() + timeout
    while len(data) < 65536:
        left = end - time.monotonic()
        if left <= 0:
            return None
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            return None
        block = os.read(fd, 4096)
        if not block:
            break
        data += block
    try:
        info = json.loads(data)
        return info if isinstance(info, dict) and isinstance(info.get("child-pid"), int) else None
    except ValueError:
        return None


read_info = _read_info


def wait_readable(fd: int, timeout: float) -> bool:
    import select
    ready, _, _ = select.select([fd], [], [], timeout)
    return bool(ready)
