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
from pathlib import Path
from typing import Mapping

import numpy as np
from mcap.writer import CompressionType, IndexType, Writer

from .. import __version__
from .wire import columns_of, columns_to_json, encode, schema

PROFILE = "smcbench"
FORMAT_VERSION = "2"  # 2: data-section CRC always written
#: nanoseconds between two steps of log time
PERIOD_NS = 1_000_000
#: rows per batch message (4096-16384) and an upper bound on a batch's bytes
BATCH_ROWS = 16384
BATCH_BYTES = 8 << 20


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


def write_log(path: str | os.PathLike, tables: Mapping[str, Mapping[str, np.ndarray]],
              metadata: Mapping[str, str], message_names: Mapping[str, str]) -> str:
    """Write ``tables`` (topic -> columns) to ``path``; return the file's SHA-256.

    ``message_names`` maps each topic to its fully qualified protobuf message name.  The file is
    written to a temporary name in the same folder, synced, and renamed into place, so an
    interrupted write never leaves a file that looks complete.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as stream:
            writer = Writer(stream, chunk_size=BATCH_BYTES * 4, compression=CompressionType.ZSTD,
                            index_types=IndexType.ALL, use_chunking=True, use_statistics=True,
                            use_summary_offsets=True, enable_crcs=True, enable_data_crcs=True)
            writer.start(profile=PROFILE, library=library_string())
            end_time = 0
            for topic, table in tables.items():
                cols = columns_of(table)
                arrays = [np.asarray(table[c.name]) for c in cols]
                full = message_names[topic]
                package, message = full.rsplit(".", 1)
                schema_id = writer.register_schema(full, "protobuf", schema(package, message, cols))
                channel_id = writer.register_channel(topic, "protobuf", schema_id,
                                                     metadata={"columns": columns_to_json(cols)})
                n = arrays[0].shape[0] if arrays else 0
                row_bytes = sum(a.dtype.itemsize * int(np.prod(a.shape[1:], dtype=np.int64))
                                for a in arrays)
                step = _batch_rows(row_bytes)
                for seq, start in enumerate(range(0, max(n, 1), step)):
                    data = encode(start, [a[start:start + step] for a in arrays])
                    log_time = start * PERIOD_NS
                    writer.add_message(channel_id, log_time=log_time, publish_time=log_time,
                                       data=data, sequence=seq)
                    writer.flush()  # one batch per chunk: topics can be read separately
                end_time = max(end_time, max(n - 1, 0) * PERIOD_NS)
            meta = dict(metadata)
            meta.update({"format_version": FORMAT_VERSION, "end_time_ns": str(end_time),
                         "tables": json.dumps(sorted(tables))})
            writer.add_metadata("smcbench", {k: str(v) for k, v in sorted(meta.items())})
            writer.finish()
            stream.flush()
            os.fsync(stream.fileno())
        digest = file_sha256(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return digest


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
