"""Files written whole or not at all, and JSON files read with one-line errors.

Every file the package writes for others to read (records, manifests, leaderboards, exports) goes
through a temporary file in the same folder, renamed into place: a reader, or a run killed
halfway, sees the old file or the new one, never a part.  The temporary's name carries the
writer's process id and host, so a later run can tell a dead writer's leftovers from a live
writer's file (:func:`remove_stale_temporaries`).
"""
from __future__ import annotations

import json
import os
import re
import socket
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterator

#: what an unreadable file raises: an exception class taking one message
ErrorType = Callable[[str], Exception]


def temporary_path(path: Path) -> Path:
    """Where ``path`` is written before it is renamed into place: ``.NAME.PID@HOST.tmp``.

    The host keeps a cleaner on one machine from deleting the temporary file of a writer that
    runs on another (instance folders may be shared, for example over NFS by cluster workers).
    """
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}@{socket.gethostname()}.tmp")


@contextmanager
def atomic_file(path: Path, fsync: bool = False) -> Iterator[BinaryIO]:
    """A binary file that replaces ``path`` when the block ends; on an exception the temporary
    file is removed and ``path`` is untouched.  ``fsync`` flushes it to disk before the rename
    (for files whose loss after a crash would be taken for completeness)."""
    path = Path(path)
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as f:
            yield f
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write(path: Path, data: str | bytes, fsync: bool = False) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; see :func:`atomic_file`."""
    with atomic_file(path, fsync=fsync) as f:
        f.write(data.encode("utf-8") if isinstance(data, str) else data)


def first_line(exc: BaseException, limit: int = 200) -> str:
    """An exception's message as one line, for errors that must stay one line."""
    return (str(exc).splitlines() or [type(exc).__name__])[0][:limit]


def read_json(path: Path, what: str, error: ErrorType, missing: str | None = None) -> Any:
    """The JSON value in ``path``; a file that cannot be read or parsed raises ``error`` with one
    line naming the file and ``what`` it should hold (``missing``: the message when it is absent)."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        if missing is not None and isinstance(exc, FileNotFoundError):
            raise error(f"{path}: {missing}") from None
        raise error(f"{path}: cannot read {what} ({exc.strerror or first_line(exc)})") from None
    except ValueError as exc:       # not UTF-8, not JSON, or a number too long to convert
        raise error(f"{path}: unreadable {what}: malformed JSON ({first_line(exc)})") from None


def read_json_object(path: Path, what: str, error: ErrorType, missing: str | None = None) -> dict[str, Any]:
    """The JSON object in ``path``, as :func:`read_json`; any other JSON value is an error too."""
    value = read_json(path, what, error, missing)
    if not isinstance(value, dict):
        raise error(f"{path}: a {what} must be a JSON object")
    return value


_TEMPORARY = re.compile(r"\.(\d+)(?:@(.*))?\.tmp$")


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete temporary files (``.NAME.PID@HOST.tmp``) left by writers of this machine that no
    longer run; another host's are left alone (its writer may be alive)."""
    removed = []
    here = socket.gethostname()
    for tmp in Path(folder).glob(".*.tmp"):
        m = _TEMPORARY.search(tmp.name)
        if not m or (m.group(2) is not None and m.group(2) != here):
            continue
        pid = int(m.group(1))
        if pid != os.getpid() and not _alive(pid):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
