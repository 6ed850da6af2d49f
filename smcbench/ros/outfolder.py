"""The import's output folder, written whole or not at all.

An import writes its instance into a hidden staging folder beside ``--out`` (under the same
name, so the manifest names the instance as ``--out`` does) and renames it into place once
every file is written; on any failure the staging folder is removed and ``--out`` is as it
was.  An earlier import at ``--out`` is replaced; an existing folder holding anything else (a
generated dataset included) is refused: an import never deletes what it did not write.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

#: the file that marks a folder as a dataset instance
MANIFEST = "manifest.json"


class OutputError(ValueError):
    """An output folder an import cannot write or replace; names the folder."""


def check_out(out: Path) -> None:
    """Refuse ``out`` unless it is absent, an empty folder, or a dataset folder (one line)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: --out is a file, not a folder")
    base = out.absolute().parent
    while not base.exists():
        base = base.parent
    if not base.is_dir() or not os.access(base, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: cannot write the dataset folder there ({base} is not a "
                          f"writable folder)")
    if not out.is_dir() or not any(out.iterdir()):
        return
    if not (out / MANIFEST).is_file():
        raise OutputError(f"{out}: --out is a folder holding other files (not a dataset "
                          f"folder); give a new or empty folder")
    try:
        world = json.loads((out / MANIFEST).read_text())["spec"]["world"]
    except (ValueError, KeyError, TypeError, OSError):
        world = None
    from ..worlds import WORLDS
    if not (isinstance(world, str) and world in WORLDS and WORLDS[world].recorded):
        raise OutputError(f"{out}: --out is a dataset folder of world {world!r}, not an earlier "
                          f"import; give a new or empty folder")


@contextmanager
def staged(out: Path) -> Iterator[Path]:
    """A fresh folder to write the instance into; renamed to ``out`` when the block ends
    without error, removed (``out`` untouched) when it raises."""
    out = Path(out)
    check_out(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.importing-", dir=out.parent))
    except OSError as exc:
        raise OutputError(f"{out}: cannot write the dataset folder there "
                          f"({exc.strerror or exc})") from None
    try:
        yield stage / out.name
        _publish(stage / out.name, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _publish(new: Path, out: Path) -> None:
    """Rename ``new`` to ``out``; an existing ``out`` is moved aside first, then removed."""
    if not out.exists():
        os.replace(new, out)
        return
    old = new.parent / f"{out.name}.replaced"
    os.replace(out, old)
    try:
        os.replace(new, out)
    except OSError:
        os.replace(old, out)
        raise
