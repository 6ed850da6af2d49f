"""Export a log as per-step JSON messages with JSON schemas, for viewing and plotting in Foxglove.

This is for looking at data, not for computing on it: per-step messages are two orders of
magnitude slower to write and read than the columnar batches of the dataset logs.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from .files import atomic_file
from .logs import PERIOD_NS, LogReader
from .logs.writer import library_string

_JSON_TYPES = {"f": "number", "i": "integer", "u": "integer"}


def _schema(title: str, table: dict[str, np.ndarray]) -> bytes:
    props = {}
    for name, arr in table.items():
        kind = _JSON_TYPES[arr.dtype.kind]
        props[name] = ({"type": kind} if arr.ndim == 1 else
                       {"type": "array", "items": {"type": kind}})
    return json.dumps({"title": title, "type": "object", "properties": props},
                      sort_keys=True).encode()


def export_foxglove(src: Path, dst: Path, max_steps: int | None = None) -> int:
    """Write observations (``/obs``) and per-step truth (``/truth``) of ``src`` step by step."""
    reader = LogReader(src)
    tables = {"/obs": reader.table("/obs")}
    if "/truth" in reader.topics:
        tables["/truth"] = reader.table("/truth")
    n = len(tables["/obs"]["t"]) if max_steps is None else min(max_steps, len(tables["/obs"]["t"]))
    count = 0
    with atomic_file(dst) as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library=library_string())
        for topic, table in tables.items():
            sid = w.register_schema(f"smcbench{topic.replace('/', '.')}", "jsonschema",
                                    _schema(topic, table))
            cid = w.register_channel(topic, "json", sid)
            rows = {k: v[:n].tolist() for k, v in table.items()}
            keys = list(rows)
            for i in range(n):  # per-step messages are the point of this export
                msg = json.dumps({k: rows[k][i] for k in keys}, separators=(",", ":")).encode()
                w.add_message(cid, log_time=i * PERIOD_NS, publish_time=i * PERIOD_NS,
                              data=msg, sequence=i)
                count += 1
        w.add_metadata("smcbench", {"source": src.name, "spec": reader.metadata.get("spec", "")})
        w.finish()
    return count
