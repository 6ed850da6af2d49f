"""Atomic writes, JSON files read with one-line errors, and simulation kept apart from files."""
from __future__ import annotations

import ast
import os

import pytest

from smcbench import files
from smcbench.files import atomic_file, atomic_write, read_json, read_json_object

from conftest import ROOT


class Refused(ValueError):
    pass


def test_an_atomic_write_replaces_the_file_whole_and_leaves_nothing_beside_it(tmp_path):
    path = tmp_path / "board.md"
    path.write_text("old")
    atomic_write(path, "new ± text\n")
    assert path.read_text(encoding="utf-8") == "new ± text\n"
    atomic_write(path, b"\x00bytes")
    assert path.read_bytes() == b"\x00bytes"
    assert [p.name for p in tmp_path.iterdir()] == ["board.md"]


def test_a_failed_atomic_write_keeps_the_old_file_and_removes_its_temporary(tmp_path):
    path = tmp_path / "record.json"
    path.write_text("old")
    seen = []
    with pytest.raises(RuntimeError, match="disk on fire"):
        with atomic_file(path) as f:
            f.write(b"half")
            seen.append(files.temporary_path(path))
            raise RuntimeError("disk on fire")
    tmp = seen[0]
    assert tmp.parent == tmp_path and f".{os.getpid()}@" in tmp.name   # same folder, per process
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["record.json"]


def test_an_atomic_write_syncs_only_when_asked(tmp_path, monkeypatch):
    synced = []
    real = os.fsync
    monkeypatch.setattr(files.os, "fsync", lambda fd: synced.append(fd) or real(fd))
    atomic_write(tmp_path / "a", "x")
    assert synced == []
    atomic_write(tmp_path / "b", "x", fsync=True)
    assert len(synced) == 1


@pytest.mark.parametrize("content, needle", [
    (None, "cannot read record (No such file or directory)"),
    ("{\"a\": ", "unreadable record: malformed JSON (Expecting value"),
    (b"\xff\xfe", "unreadable record: malformed JSON ("),
    ("[1, 2]", "a record must be a JSON object"),
    ("7", "a record must be a JSON object"),
])
def test_a_bad_json_object_file_is_a_one_line_error_naming_it(tmp_path, content, needle):
    path = tmp_path / "r.json"
    if isinstance(content, str):
        path.write_text(content)
    elif content is not None:
        path.write_bytes(content)
    with pytest.raises(Refused) as exc:
        read_json_object(path, "record", Refused)
    text = str(exc.value)
    assert text.startswith(f"{path}: ") and needle in text and "\n" not in text


def test_a_missing_file_can_say_why_it_is_missing(tmp_path):
    with pytest.raises(Refused, match=r"manifest.json: no manifest \(generation incomplete\?\)$"):
        read_json_object(tmp_path / "manifest.json", "manifest", Refused,
                         missing="no manifest (generation incomplete?)")


def test_read_json_returns_any_value_and_read_json_object_only_objects(tmp_path):
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "obj.json").write_text('{"a": 1}')
    assert read_json(tmp_path / "list.json", "keys", Refused) == [1, 2]
    assert read_json_object(tmp_path / "obj.json", "spec", Refused) == {"a": 1}


def _imports(path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            out.add("." * node.level + (node.module or ""))
    return out


def test_simulation_imports_nothing_that_touches_files():
    """The worlds know nothing of files, and neither does the code that runs them."""
    found = _imports(ROOT / "smcbench" / "simulate.py")
    touching = {"os", "pathlib", "io", "shutil", "tempfile", ".files", ".storage", ".logs",
                ".generate", ".dataset"}
    assert not found & touching, found & touching
