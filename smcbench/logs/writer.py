"""Write one split of a dataset instance as an MCAP log, atomically and deterministically.

The log holds named *tables* (columns with one row per step, episode or query).  Each table is
one channel with its own protobuf schema; each batch of rows is one message in a chunk of its
own, so readers can skip whole tables (truth, in particular) without decompressing them.  Log
time is the batch's first row times a fixed period: no wall clock anywhere.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np
from mcap.writer import CompressionType, IndexType, Writer

from ..versions import __version__
from ..files import temporary_path
from .wire import Column, WireError, columns_of, columns_to_json, encode, schema

PROFILE = "smcbench"
FORMAT_VERSION = "3"  # 2: data-section CRC always written; 3: streamed batches, row counts
#: nanoseconds between two steps of log time
PERIOD_NS = 1_000_000
#: rows per batch message (4096-16384) and an upper bound on a batch's bytes
BATCH_ROWS = 16384
BATCH_BYTES = 8 << 20
#: the largest chunk (uncompressed) a writer may produce and a reader accepts: one batch of at
#: most ``BATCH_BYTES`` (or one row, if a row is larger) plus its records, with ample room
MAX_CHUNK_BYTES = 64 << 20


def library_string() -> str:
    return f"smcbench {__version__}"


def table_hash(tables: Mapping[str, Mapping[str, np.ndarray]]) -> str:
    """SHA-256 of the decoded content: table and column names, dtypes, shapes and bytes.

    Independent of the container and its compressor, so it survives a zstd upgrade.
    """
    h = hashlib.sha256()
    for topic in sorted(tables):
        for name, arr in tables[topic].items():
            arr = np.asarray(arr)
            dtype = np.dtype("uint8") if arr.dtype == np.bool_ else arr.dtype
            h.update(f"{topic}\0{name}\0{dtype.name}\0{arr.shape}\0".encode())
            h.update(np.ascontiguousarray(arr, dtype=dtype.newbyteorder("<")).tobytes())
    return h.hexdigest()


def _batch_rows(cols_bytes_per_row: int) -> int:
    return int(max(1, min(BATCH_ROWS, BATCH_BYTES // max(cols_bytes_per_row, 1))))


def _row_bytes(cols: list[Column]) -> int:
    return sum(np.dtype(c.dtype).itemsize * c.width for c in cols)


@dataclass
class _Table:
    """One table being written: its channel, columns, and the rows not yet in a batch."""

    channel_id: int
    columns: list[Column]
    batch_rows: int
    parts: list[list[np.ndarray]] = field(default_factory=list)   # buffered row blocks
    buffered: int = 0                                             # rows in ``parts``
    written: int = 0                                              # rows already in batches
    batches: int = 0


class LogWriter:
    """Stream tables into one MCAP log, batch by batch, in bounded memory.

    ``append(topic, columns)`` adds rows to a table (registering its channel on first use);
    rows are buffered until a batch is full and then written as one message in a chunk of its
    own.  ``close(metadata)`` writes the remainders, the metadata record (with each table's row
    count, so readers can allocate once) and the summary, syncs, and renames the temporary file
    into place; leaving the ``with`` block without closing deletes it.  Peak memory is one batch
    per table, whatever the log's length.
    """

    def __init__(self, path: str | os.PathLike, message_names: Mapping[str, str]):
        self.path = Path(path)
        self._names = dict(message_names)
        self._tmp = temporary_path(self.path)
        self._stream = open(self._tmp, "wb")
        self._writer = Writer(self._stream, chunk_size=BATCH_BYTES * 4,
                              compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                              use_chunking=True, use_statistics=True, use_summary_offsets=True,
                              enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile=PROFILE, library=library_string())
        self._tables: dict[str, _Table] = {}
        self.digest: str | None = None

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        if self.digest is None:
            self.abort()

    @property
    def rows(self) -> dict[str, int]:
        """Rows appended so far, per table."""
        return {topic: t.written + t.buffered for topic, t in self._tables.items()}

    def append(self, topic: str, table: Mapping[str, np.ndarray]) -> None:
        """Add rows to ``topic``; later calls must carry the same columns, dtypes and shapes."""
        cols = columns_of(table)
        arrays = [np.asarray(table[c.name]) for c in cols]
        if topic not in self._tables:
            full = self._names[topic]
            package, message = full.rsplit(".", 1)
            schema_id = self._writer.register_schema(full, "protobuf", schema(package, message, cols))
            channel_id = self._writer.register_channel(topic, "protobuf", schema_id,
                                                       metadata={"columns": columns_to_json(cols)})
            self._tables[topic] = _Table(channel_id, cols, _batch_rows(_row_bytes(cols)))
        t = self._tables[topic]
        if cols != t.columns:
            raise WireError(f"table {topic!r}: appended columns {cols} differ from {t.columns}")
        t.parts.append(arrays)
        t.buffered += arrays[0].shape[0] if arrays else 0
        while t.buffered >= t.batch_rows:
            self._emit(t, t.batch_rows)

    def _emit(self, t: _Table, n: int) -> None:
        """Write the first ``n`` buffered rows of table ``t`` as one batch message."""
        take, rest, got = [], [], 0
        for arrays in t.parts:
            m = arrays[0].shape[0] if arrays else 0
            if got >= n:
                rest.append(arrays)
            elif got + m <= n:
                take.append(arrays)
            else:
                k = n - got
                take.append([a[:k] for a in arrays])
                rest.append([a[k:] for a in arrays])
            got += m
        if n == 0:      # an empty table: one batch of empty columns
            batch = [np.empty((0,) + c.shape, dtype=c.dtype) for c in t.columns]
        else:
            batch = [np.concatenate([p[i] for p in take]) if len(take) > 1 else take[0][i]
                     for i in range(len(t.columns))]
        log_time = t.written * PERIOD_NS
        data = encode(t.written, batch)
        if len(data) > MAX_CHUNK_BYTES // 2:     # readers refuse chunks beyond MAX_CHUNK_BYTES
            raise WireError(f"a batch of {n} rows takes {len(data)} bytes, more than "
                            f"{MAX_CHUNK_BYTES // 2} (rows too large)")
        self._writer.add_message(t.channel_id, log_time=log_time, publish_time=log_time,
                                 data=data, sequence=t.batches)
        self._writer.flush()  # one batch per chunk: tables can be read separately
        t.parts, t.buffered, t.written, t.batches = rest, t.buffered - n, t.written + n, t.batches + 1

    def close(self, metadata: Mapping[str, str]) -> str:
        """Finish the log and move it into place; return the file's SHA-256."""
        for t in self._tables.values():
            while t.buffered > 0 or t.batches == 0:   # an empty table still gets one batch
                self._emit(t, min(t.buffered, t.batch_rows))
        rows = {topic: t.written for topic, t in self._tables.items()}
        meta = dict(metadata)
        meta.update({"format_version": FORMAT_VERSION,
                     "end_time_ns": str(max([max(r - 1, 0) * PERIOD_NS for r in rows.values()] or [0])),
                     "tables": json.dumps(sorted(rows)),
                     "rows": json.dumps(rows, sort_keys=True)})
        self._writer.add_metadata("smcbench", {k: str(v) for k, v in sorted(meta.items())})
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        digest = file_sha256(self._tmp)
        os.replace(self._tmp, self.path)
        self.digest = digest
        return digest

    def abort(self) -> None:
        """Drop the unfinished log: nothing at ``path`` is touched."""
        if not self._stream.closed:
            self._stream.close()
        self._tmp.unlink(missing_ok=True)


def write_log(path: str | os.PathLike, tables: Mapping[str, Mapping[str, np.ndarray]],
              metadata: Mapping[str, str], message_names: Mapping[str, str]) -> str:
    """Write ``tables`` (topic -> columns) to ``path``; return the file's SHA-256.

    ``message_names`` maps each topic to its fully qualified protobuf message name.  The file is
    written to a temporary name in the same folder, synced, and renamed into place, so an
    interrupted write never leaves a file that looks complete.
    """
    with LogWriter(path, message_names) as log:
        for topic, table in tables.items():
            log.append(topic, table)
        return log.close(metadata)


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
