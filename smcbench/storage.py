"""Dataset instances on disk: where they live, writing one, and checking one against its manifest.

An instance is a folder holding one MCAP log per split and a ``manifest.json`` written last:
a folder without a manifest, or with one whose files do not match, is never taken as complete.
What the logs hold comes from elsewhere (:mod:`smcbench.simulate`); this module only stores
and checks it.
"""
from __future__ import annotations

import json
import logging
import os
import re
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, NoReturn

import numpy as np

from .files import atomic_write, first_line, read_json_object, remove_stale_temporaries
from .logs import LogError, LogReader, file_sha256
from .logs.writer import FORMAT_VERSION, LogWriter
from .simulate import SPLITS, TOPICS, Sink, content_sha256
from .spec import DatasetSpec, SpecError, resolve, standard_names
from .versions import package_versions

logger = logging.getLogger(__name__)

#: the files an instance folder holds besides its manifest: exactly one log per split
EXPECTED_FILES = tuple(f"{split}.mcap" for split in SPLITS)
#: the libraries whose versions a manifest records (they shape the bytes or the content)
DATA_PACKAGES = ("mcap", "zstandard", "numpy", "protobuf", "scikit-learn")
_HEX64 = re.compile(r"[0-9a-f]{64}")


try:
    import fcntl
except ImportError:  # not a POSIX system: generation is still atomic, only not deduplicated
    fcntl = None


@contextmanager
def instance_lock(folder: Path) -> Iterator[None]:
    """An exclusive ``flock`` on the instance folder itself (threads and processes of one
    machine, and NFSv4), so no lock file is left in it; where the file system has no locks,
    none (generation stays atomic)."""
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder, os.O_RDONLY)
    try:
        try:
            locked = fcntl is not None and fcntl.flock(fd, fcntl.LOCK_EX) is None
        except OSError:
            locked = False
        try:
            yield
        finally:
            if locked:
                fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


class VerifyError(ValueError):
    """A dataset folder whose files do not match its manifest; names the file."""


def data_dir() -> Path:
    """Where dataset instances live: ``$SMCBENCH_DATA`` or ``~/.cache/smcbench``."""
    return Path(os.environ.get("SMCBENCH_DATA", "~/.cache/smcbench")).expanduser()


def instance_dir(spec: DatasetSpec, seed: int, root: Path | None = None) -> Path:
    """The folder of instance ``seed`` of ``spec`` under ``root`` (default :func:`data_dir`)."""
    return (root or data_dir()) / f"{spec.instance_name}-s{seed}"


def write_instance(folder: Path, spec: DatasetSpec, seed: int,
                   fill: Callable[[Sink], None]) -> dict[str, Any]:
    """Write an instance into ``folder`` from the blocks ``fill`` passes to its sink; return the
    manifest.

    Each split's log is written under a temporary name and renamed; the manifest is written
    last (atomically, synced), after every log is in place.  Temporary files of writers of
    this machine that died are removed first.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(folder)
    description = json.dumps(spec.make_world(seed).description(), sort_keys=True)
    names = {topic: f"smcbench.{spec.world}.{message}" for topic, message in TOPICS.items()}
    logs = {split: LogWriter(folder / f"{split}.mcap", names) for split in SPLITS}
    episodes = {split: _EpisodeCounter() for split in SPLITS}

    def sink(split: str, topic: str, cols: dict[str, np.ndarray]) -> None:
        logs[split].append(topic, cols)
        if topic == "/obs":
            episodes[split].add(cols["episode"])
    try:
        fill(sink)
        files, splits = {}, {}
        for split in SPLITS:
            logger.info("writing %s.mcap", split)
            log = logs[split]
            n_steps = log.rows["/obs"]
            meta = {"spec": json.dumps(spec.to_json(), sort_keys=True), "seed": str(seed),
                    "split": split, "n_steps": str(n_steps), "description": description}
            digest = log.close(meta)
            path = folder / f"{split}.mcap"
            files[f"{split}.mcap"] = {"sha256": digest, "bytes": path.stat().st_size}
            splits[split] = {"steps": int(n_steps), "episodes": episodes[split].count,
                             "content_sha256": LogReader(path).content_hash()}
            if split == "test":
                splits[split]["queries"] = int(log.rows["/queries"])
    finally:
        for log in logs.values():
            if log.digest is None:
                log.abort()
    total = content_sha256({s: splits[s]["content_sha256"] for s in SPLITS})
    expected = spec.content_sha256.get(str(seed))
    manifest = {
        "dataset": spec.name, "version": spec.version, "seed": seed,
        "format_version": FORMAT_VERSION,
        "instance": folder.name, "spec": spec.to_json(),
        "versions": package_versions(DATA_PACKAGES, absent="absent"), "files": files,
        "splits": splits, "content_sha256": total,
        "matches_pinned_hash": None if not expected else expected == total,
    }
    atomic_write(folder / "manifest.json", json.dumps(manifest, indent=2, sort_keys=True) + "\n",
                 fsync=True)
    return manifest


class _EpisodeCounter:
    """Distinct episode ids of a split seen block by block (ids may repeat across blocks)."""

    def __init__(self) -> None:
        self.seen: set[int] = set()

    def add(self, episode: np.ndarray) -> None:
        self.seen.update(np.unique(episode).tolist())

    @property
    def count(self) -> int:
        return len(self.seen)


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True)


def read_manifest(folder: Path) -> dict[str, Any]:
    """The manifest of an instance folder, checked for structure (not yet against the logs).

    Every field the package reads is checked for its type, the file list must name exactly
    the expected split logs (no other names, nothing outside the folder), and the total
    content hash must be the one of the splits' hashes; anything else is a one-line
    :class:`VerifyError` naming the manifest.
    """
    path = Path(folder) / "manifest.json"
    manifest = read_json_object(path, "manifest", VerifyError,
                                missing="no manifest (generation incomplete?)")
    _check_manifest(path, manifest)
    return manifest


def _check_manifest(path: Path, m: dict[str, Any]) -> None:
    def fail(msg: str) -> NoReturn:
        raise VerifyError(f"{path}: {msg}")

    def is_int(x) -> bool:
        return isinstance(x, int) and not isinstance(x, bool) and x >= 0

    def is_hex(x) -> bool:
        return isinstance(x, str) and _HEX64.fullmatch(x) is not None

    for key in ("files", "splits", "spec", "seed", "content_sha256"):
        if key not in m:
            fail(f"manifest lacks field {key!r}")
    if not is_int(m["seed"]):
        fail(f"field 'seed' must be a non-negative integer, not {m['seed']!r:.40}")
    if not is_hex(m["content_sha256"]):
        fail("field 'content_sha256' must be a SHA-256 in hex")
    try:
        DatasetSpec.from_json(m["spec"])
    except SpecError as exc:
        fail(str(exc))
    files = m["files"]
    if not isinstance(files, dict):
        fail("field 'files' must be an object")
    for name in files:
        if "/" in name or "\\" in name or name in ("", ".", "..") or name.startswith("."):
            fail(f"manifest names a file outside the folder or hidden: {name!r:.80}")
    if sorted(files) != sorted(EXPECTED_FILES):
        fail(f"manifest lists files {sorted(files)!r:.120}, expected exactly "
             f"{' and '.join(EXPECTED_FILES)}")
    for name, info in files.items():
        if not isinstance(info, dict) or not is_hex(info.get("sha256")) or not is_int(info.get("bytes")):
            fail(f"entry {name!r} of field 'files' needs a hex 'sha256' and an integer 'bytes'")
    splits = m["splits"]
    if not isinstance(splits, dict):
        fail("field 'splits' must be an object")
    if sorted(splits) != sorted(SPLITS):
        fail(f"manifest lists splits {sorted(splits)!r:.120}, expected exactly {' and '.join(SPLITS)}")
    for split, info in splits.items():
        if not isinstance(info, dict) or not is_hex(info.get("content_sha256")):
            fail(f"split {split!r} needs a hex 'content_sha256'")
        for key in ("steps", "episodes") + (("queries",) if split == "test" else ()):
            if not is_int(info.get(key)):
                fail(f"split {split!r} needs an integer {key!r}")
    if content_sha256({s: splits[s]["content_sha256"] for s in SPLITS}) != m["content_sha256"]:
        fail("field 'content_sha256' is not the hash of its splits' content hashes")


def _standard_spec(path: Path, manifest: dict) -> DatasetSpec | None:
    """The standard dataset (with the manifest's overrides) the manifest claims, or None for a
    spec of another name; refuses a manifest whose spec is not exactly that dataset's."""
    raw = manifest["spec"]
    name = raw["name"]
    if name not in standard_names():
        return None
    try:
        spec = resolve(name, raw.get("overrides") or None)
    except SpecError as exc:
        raise VerifyError(f"{path}: spec is no valid variant of dataset {name!r} ({first_line(exc)})") from None
    if _canonical(spec.to_json()) != _canonical(raw):
        raise VerifyError(f"{path}: spec differs from dataset {name!r} "
                          f"{'with its overrides' if spec.overrides else 'v' + spec.version}")
    return spec


def _check_logs(folder: Path, manifest: dict, deep: bool) -> None:
    """Each expected log against the manifest: size, SHA-256, its own metadata (spec, seed,
    split and steps) and, if ``deep``, its decoded content hash."""
    spec_json = _canonical(manifest["spec"])
    for split in SPLITS:
        name = f"{split}.mcap"
        path = folder / name
        info = manifest["files"][name]
        if not path.is_file():
            raise VerifyError(f"{path}: missing")
        size = path.stat().st_size
        if size != info["bytes"]:
            raise VerifyError(f"{path}: {size} bytes, the manifest says {info['bytes']}")
        if file_sha256(path) != info["sha256"]:
            raise VerifyError(f"{path}: SHA-256 does not match the manifest")
        try:
            log = LogReader(path)
            meta = log.metadata
            if _canonical(log.spec()) != spec_json:
                raise VerifyError(f"{path}: the log's spec differs from the manifest's")
            if meta.get("seed") != str(manifest["seed"]):
                raise VerifyError(f"{path}: the log is of seed {meta.get('seed')!r:.40}, the manifest "
                                  f"says {manifest['seed']}")
            if meta.get("split") != split:
                raise VerifyError(f"{path}: the log holds split {meta.get('split')!r:.40}, "
                                  f"expected {split!r}")
            steps = manifest["splits"][split]["steps"]
            if log.n_steps() != steps:
                raise VerifyError(f"{path}: the log holds {log.n_steps()} steps, the manifest says {steps}")
            digest = log.content_hash() if deep else None
        except LogError as exc:
            raise VerifyError(str(exc)) from None
        if deep and digest != manifest["splits"][split]["content_sha256"]:
            raise VerifyError(f"{path}: decoded content does not match the manifest's hash")


def _check_pinned(path: Path, manifest: dict, spec: DatasetSpec | None) -> None:
    pinned = spec.content_sha256.get(str(manifest["seed"])) if spec is not None else None
    if pinned and manifest["content_sha256"] != pinned:
        raise VerifyError(f"{path}: content {manifest['content_sha256'][:16]} differs from the "
                          f"pinned hash of dataset {spec.name!r} seed {manifest['seed']}")


def is_complete(folder: Path, spec: DatasetSpec, seed: int) -> bool:
    """Whether a folder already holds this instance: the manifest is this spec's and seed's,
    and the logs' files, metadata and decoded content match it (and the pinned hash, for a
    standard dataset); anything else regenerates."""
    folder = Path(folder)
    try:
        m = read_manifest(folder)
        if (_canonical(m["spec"]) != _canonical(spec.to_json()) or m["seed"] != seed
                or m.get("format_version") != FORMAT_VERSION):
            return False
        _check_pinned(folder / "manifest.json", m, spec)
        _check_logs(folder, m, deep=True)
    except VerifyError:
        return False
    return True


def verify(folder: str | os.PathLike, deep: bool = True) -> dict[str, Any]:
    """Check a dataset folder against what it must contain, not what its manifest says.

    The manifest must be well formed and list exactly the split logs; for a standard dataset
    its spec must be that dataset's (with its overrides) and its content hash the pinned one
    of its seed.  Each log must have the manifest's size and SHA-256 and carry the manifest's
    spec, seed and split in its own metadata.  With ``deep`` (the default) each log's tables
    are decoded and hashed and must match the manifest's content hashes: only deep
    verification proves the content.  ``deep=False`` (``smcbench verify --quick``) checks the
    structure, each file's SHA-256 against the manifest and the logs' metadata, so it detects
    damage to the files but takes the manifest's content hashes on trust.

    Returns the manifest; raises :class:`VerifyError` naming the first file at fault.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise VerifyError(f"{folder}: not a dataset folder")
    manifest = read_manifest(folder)
    path = folder / "manifest.json"
    spec = _standard_spec(path, manifest)
    _check_logs(folder, manifest, deep)
    _check_pinned(path, manifest, spec)
    return manifest
