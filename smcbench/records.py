"""Result records: one JSON file per (method, dataset instance, seed, track), written once.

A record carries everything needed to trust and repeat its numbers: the method (name,
hyper-parameters, code hash), the dataset (name, version, content hash, seeds), the metrics,
timings and memory, versions, the exact command.  Its ``digest`` is the SHA-256 of the rest
(but an optional ``signature``), so a record edited by hand is detected; the digest is unkeyed,
so anyone can re-seal an edited record: only a maintainer's Ed25519 ``signature`` over the sealed
record (:mod:`smcbench.signing`) says who made it.  Records are written atomically (temporary
file, rename).
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping

from .files import atomic_write, read_json_object

SCHEMA = "smcbench.record/1"
REQUIRED = ("schema", "method", "dataset", "track", "seed", "status", "metrics", "digest")


class RecordError(ValueError):
    """A record that is malformed or whose digest does not match; names the file."""


#: fields outside the digest: the digest itself, and the signature made over the sealed record
#: (so sealing and signing compose, and records sealed before signatures existed still verify)
UNSEALED = ("digest", "signature")


def canonical(record: dict[str, Any], without: tuple[str, ...] = UNSEALED) -> bytes:
    """The record's canonical JSON bytes (sorted keys, compact, no NaN), less ``without``."""
    body = {k: v for k, v in record.items() if k not in without}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _canonical(record: dict[str, Any]) -> bytes:
    return canonical(record)


def seal(record: dict[str, Any]) -> dict[str, Any]:
    """Return the record with its digest set."""
    out = dict(record)
    out["digest"] = hashlib.sha256(_canonical(out)).hexdigest()
    return out


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "method"


def record_path(root: Path, record: dict[str, Any]) -> Path:
    m, d = record["method"], record["dataset"]
    tag = hashlib.sha256(json.dumps([m["name"], m["params"]], sort_keys=True).encode()).hexdigest()[:8]
    private = "__private" if d.get("private_seed") is not None else ""
    name = f"{slug(m['label'])}-{tag}__{record['track']}__s{record['seed']}{private}.json"
    return Path(root) / slug(d["name"]) / name


def write_record(root: Path, record: dict[str, Any]) -> Path:
    """Write a sealed record atomically; return its path (an existing file is replaced)."""
    record = seal(record)
    path = record_path(root, record)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, json.dumps(record, indent=1, sort_keys=True, allow_nan=False) + "\n",
                 fsync=True)
    return path


def read_record(path: Path) -> dict[str, Any]:
    """Read and check one record: JSON, required fields, digest."""
    rec = read_json_object(path, "record", RecordError)
    missing = [k for k in REQUIRED if k not in rec]
    if missing:
        raise RecordError(f"{path}: record lacks field {missing[0]!r}")
    if rec["schema"] != SCHEMA:
        raise RecordError(f"{path}: unknown record schema {rec['schema']!r}")
    try:
        digest = hashlib.sha256(_canonical(rec)).hexdigest()
    except ValueError:
        raise RecordError(f"{path}: record holds non-finite numbers") from None
    if digest != rec["digest"]:
        raise RecordError(f"{path}: digest does not match the content (edited by hand?)")
    return rec


TRACKS = ("known-k", "unknown-k")
STATUSES = ("ok", "error")


def _kind(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean",
            int: "an integer", float: "a number", type(None): "null"}.get(type(value),
                                                                          type(value).__name__)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return (_is_int(value) or isinstance(value, float)) and math.isfinite(value)


def validate(rec: dict[str, Any], path: Path | str) -> dict[str, Any]:
    """Check the type of every field the leaderboard and ``reproduce`` read; return ``rec``.

    Raises :class:`RecordError` naming the file and the first wrong field, e.g.
    ``results/x.json: field 'metrics.ari' must be a finite number or null, not a string``.
    """
    def bad(field: str, want: str, value: Any) -> RecordError:
        return RecordError(f"{path}: field {field!r} must be {want}, not {_kind(value)}")

    def need(obj: dict, field: str, prefix: str = "") -> Any:
        if field not in obj:
            raise RecordError(f"{path}: record lacks field {prefix + field!r}")
        return obj[field]

    def string(obj: dict, field: str, prefix: str) -> None:
        value = need(obj, field, prefix)
        if not isinstance(value, str):
            raise bad(prefix + field, "a string", value)

    def mapping(value: Any, field: str) -> dict:
        if not isinstance(value, dict):
            raise bad(field, "an object", value)
        return value

    m = mapping(need(rec, "method"), "method")
    for f in ("name", "label", "code", "code_sha256"):
        string(m, f, "method.")
    mapping(need(m, "params", "method."), "method.params")
    if not isinstance(need(m, "reference", "method."), bool):
        raise bad("method.reference", "true or false", m["reference"])

    d = mapping(need(rec, "dataset"), "dataset")
    for f in ("name", "version", "content_sha256"):
        string(d, f, "dataset.")
    private = need(d, "private_seed", "dataset.")
    if private is not None and not _is_int(private):
        raise bad("dataset.private_seed", "an integer or null", private)
    if "overrides" in d and not isinstance(d["overrides"], dict):
        raise bad("dataset.overrides", "an object", d["overrides"])

    if need(rec, "track") not in TRACKS:
        raise RecordError(f"{path}: field 'track' must be one of {', '.join(TRACKS)}")
    seed = need(rec, "seed")
    if not _is_int(seed):
        raise bad("seed", "a non-negative integer", seed)
    if seed < 0:
        raise RecordError(f"{path}: field 'seed' must be a non-negative integer, not {seed}")
    if need(rec, "status") not in STATUSES:
        raise RecordError(f"{path}: field 'status' must be one of {', '.join(STATUSES)}")
    if "n_contingencies" in rec and rec["n_contingencies"] is not None \
            and not _is_int(rec["n_contingencies"]):
        raise bad("n_contingencies", "an integer or null", rec["n_contingencies"])

    for key, value in mapping(need(rec, "metrics"), "metrics").items():
        if key == "predictor" and isinstance(value, str):
            continue
        if value is not None and not _is_number(value):
            raise bad(f"metrics.{key}", "a finite number or null", value)
    for key, value in mapping(need(rec, "timing"), "timing").items():
        if value is not None and not _is_number(value):
            raise bad(f"timing.{key}", "a finite number or null", value)
    versions = mapping(need(rec, "versions"), "versions")
    for key, value in versions.items():
        if not isinstance(value, str):
            raise bad(f"versions.{key}", "a string", value)
    need(versions, "smcbench", "versions.")
    string(rec, "date", "")
    if rec.get("error") is not None and not isinstance(rec["error"], dict):
        raise bad("error", "an object or null", rec["error"])
    return rec


def is_current(path: Path, code_sha256: str, content_sha256: str,
               overrides: dict[str, Any] | None = None, version: str | None = None) -> bool:
    """A record at ``path`` exists, is intact and well-formed, succeeded, and was made by this
    code on this data with these dataset overrides, of this dataset ``version`` when given (a
    malformed record is recomputed, not a traceback): what ``evaluate`` and ``reproduce`` keep
    instead of running again.  A new version may keep the data and change how it is scored, so
    a record of another version is stale even when its content hash matches."""
    if not Path(path).exists():
        return False
    try:
        rec = validate(read_record(Path(path)), path)
    except RecordError:
        return False
    return (rec["status"] == "ok" and rec["method"]["code_sha256"] == code_sha256
            and rec["dataset"]["content_sha256"] == content_sha256
            and (version is None or rec["dataset"]["version"] == version)
            and (overrides is None or (rec["dataset"].get("overrides") or {}) == overrides))


def iter_records(root: Path) -> Iterator[tuple[Path, dict[str, Any]]]:
    """All records under ``root`` in sorted path order (temporary files are skipped)."""
    for path in sorted(Path(root).rglob("*.json")):
        if path.name.startswith("."):
            continue
        yield path, read_record(path)


# -- typed records -----------------------------------------------------------------------------
@dataclass(frozen=True)
class MethodInfo:
    """Who made a record: the method's name, label, hyper-parameters and code."""

    name: str
    label: str
    params: Mapping[str, Any]
    reference: bool
    code_sha256: str
    code: str


@dataclass(frozen=True)
class DatasetInfo:
    """The instance a record was made on."""

    name: str
    version: str
    content_sha256: str
    seed: int | None = None
    instance: str = ""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    private_seed: int | None = None

    @property
    def private(self) -> bool:
        """A verification run: fresh seeds drawn by the worker."""
        return self.private_seed is not None


@dataclass(frozen=True)
class RunError:
    """Where and why a run failed."""

    stage: str
    message: str
    log_tail: str = ""
    traceback: str = ""


@dataclass(frozen=True)
class Record:
    """One result record as a typed, read-only object (the JSON file is its serial form).

    ``Record.from_disk(path)`` reads, checks the digest and validates every field
    (:func:`read_record`, :func:`validate`); ``to_disk(root)`` writes it back sealed, at its
    :func:`record_path`; ``to_dict()`` is the JSON object, unchanged, that digests and
    signatures are computed over.
    """

    method: MethodInfo
    dataset: DatasetInfo
    track: str
    seed: int
    status: str
    metrics: Mapping[str, float | str | None]
    timing: Mapping[str, float | None]
    versions: Mapping[str, str]
    date: str
    command: str = ""
    n_contingencies: int | None = None
    error: RunError | None = None
    digest: str = ""
    signed: bool = False
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def metric(self, name: str) -> float | str | None:
        """A metric's value, or None where the record has none (a failed run has none)."""
        return self.metrics.get(name)

    @classmethod
    def from_dict(cls, rec: Mapping[str, Any], where: Path | str = "record") -> "Record":
        """The typed record of a JSON object (validated; :class:`RecordError` names ``where``)."""
        if isinstance(rec, Record):
            return rec
        validate(dict(rec), where)
        m, d = rec["method"], rec["dataset"]
        err = rec.get("error")
        return cls(
            method=MethodInfo(m["name"], m["label"], dict(m["params"]), bool(m["reference"]),
                              m["code_sha256"], m["code"]),
            dataset=DatasetInfo(d["name"], str(d["version"]), d["content_sha256"], d.get("seed"),
                                d.get("instance", ""), dict(d.get("overrides") or {}),
                                d.get("private_seed")),
            track=rec["track"], seed=int(rec["seed"]), status=rec["status"],
            metrics=dict(rec["metrics"]), timing=dict(rec["timing"]),
            versions=dict(rec["versions"]), date=rec["date"], command=str(rec.get("command", "")),
            n_contingencies=rec.get("n_contingencies"),
            error=None if not err else RunError(str(err.get("stage", "")),
                                                str(err.get("message", "")),
                                                str(err.get("log_tail", "")),
                                                str(err.get("traceback", ""))),
            digest=str(rec.get("digest", "")), signed="signature" in rec, raw=dict(rec))

    @classmethod
    def from_disk(cls, path: Path) -> "Record":
        return cls.from_dict(read_record(Path(path)), path)

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(self.raw))

    def to_disk(self, root: Path) -> Path:
        return write_record(Path(root), self.to_dict())


def load(root: Path) -> list[Record]:
    """Every record under ``root``, typed and validated, in sorted path order."""
    return [Record.from_dict(rec, path) for path, rec in iter_records(root)]
