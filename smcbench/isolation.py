"""Least privilege for a method's child process (Linux), and for the evaluator that holds truth.

A separate interpreter already holds no truth.  What a process of the same user (or root) can
still reach is closed here, as far as the platform allows:

* the evaluator makes itself *non-dumpable*, so that a process without ``CAP_SYS_PTRACE`` cannot
  read its memory (``/proc/<pid>/mem``) or its open files (``/proc/<pid>/fd``);
* the child enters a private mount namespace (when it may), where the dataset folders are
  covered by an empty tmpfs and the results folder is mounted read-only;
* it then drops every capability (bounding, effective, permitted, inheritable) and sets
  ``no_new_privs``, so it can neither undo the mounts nor trace its parent.

Each step that succeeds is reported and recorded; a step the platform refuses (an unprivileged
user without user namespaces, a non-Linux system) is skipped and the record says so.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

PR_SET_DUMPABLE = 4
PR_CAPBSET_DROP = 24
PR_SET_NO_NEW_PRIVS = 38
CLONE_NEWNS = 0x00020000
CLONE_NEWUSER = 0x10000000
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC = 1, 2, 4, 8
MS_REMOUNT, MS_BIND, MS_REC, MS_PRIVATE = 32, 4096, 16384, 1 << 18
CAP_VERSION_3 = 0x20080522


def _libc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    except OSError:
        return None


PR_SET_PDEATHSIG = 1


def die_with_parent() -> bool:
    """Have the kernel kill this process (SIGKILL) when the evaluator that started it dies.

    Without it, a method whose evaluator was interrupted (Ctrl-C, a killed job, a lost Dask
    worker) would run on, unwatched by any time limit.
    """
    import signal
    libc = _libc()
    parent = os.getppid()
    ok = bool(libc) and libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    if os.getppid() != parent:      # the evaluator died before the request took effect
        os._exit(1)
    return ok


def protect_parent() -> bool:
    """Make this process non-dumpable (its memory unreadable to non-ptracing processes)."""
    libc = _libc()
    return bool(libc) and libc.prctl(PR_SET_DUMPABLE, 0, 0, 0, 0) == 0


def _mount(libc, src, target, fstype, flags, data=None) -> bool:
    enc = lambda s: None if s is None else os.fsencode(s)  # noqa: E731
    return libc.mount(enc(src), enc(target), enc(fstype), ctypes.c_ulong(flags), enc(data)) == 0


def _drop_capabilities(libc) -> bool:
    for cap in range(64):
        libc.prctl(PR_CAPBSET_DROP, cap, 0, 0, 0)     # fails quietly past the last capability

    class Header(ctypes.Structure):
        _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]

    class Data(ctypes.Structure):
        _fields_ = [("effective", ctypes.c_uint32), ("permitted", ctypes.c_uint32),
                    ("inheritable", ctypes.c_uint32)]

    header = Header(CAP_VERSION_3, 0)
    data = (Data * 2)()
    return libc.capset(ctypes.byref(header), data) == 0


def confine(hide: list[str], readonly: list[str]) -> list[str]:
    """Confine the calling (child) process; return the steps that took effect."""
    libc = _libc()
    if libc is None:
        return []
    applied = []
    if libc.unshare(CLONE_NEWNS) == 0 or (libc.unshare(CLONE_NEWUSER | CLONE_NEWNS) == 0):
        if _mount(libc, "none", "/", None, MS_REC | MS_PRIVATE):
            hidden = [p for p in hide if os.path.isdir(p) and
                      _mount(libc, "tmpfs", p, "tmpfs", MS_NOSUID | MS_NODEV | MS_NOEXEC, "size=1m,mode=0")]
            frozen = [p for p in readonly if os.path.isdir(p) and _mount(libc, p, p, None, MS_BIND | MS_REC)
                      and _mount(libc, None, p, None, MS_BIND | MS_REMOUNT | MS_RDONLY)]
            applied.append("mount namespace")
            if hidden:
                applied.append(f"hidden: {len(hidden)} data folder(s)")
            if frozen:
                applied.append(f"read-only: {len(frozen)} results folder(s)")
    if _drop_capabilities(libc):
        applied.append("capabilities dropped")
    if libc.prctl(PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) == 0:
        applied.append("no_new_privs")
    return applied
