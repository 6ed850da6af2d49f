"""Read smcbench MCAP logs back into numpy arrays, table by table, with strict checks.

Every problem a user can cause (a missing, truncated or corrupted file, a file from another
program, a schema that disagrees with its channel) surfaces as one :class:`LogError` whose
message names the file.
"""
from __future__ import annotations

import hashlib
import json
import os
import struct
import zlib
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
import zstandard
from mcap.reader import SeekingReader

from .wire import Column, WireError, check_schema, columns_from_json, decode
from .writer import BATCH_ROWS, MAX_CHUNK_BYTES, PROFILE

#: zstd cannot regenerate more than 128 KiB from a 4-byte block (an RLE block): no chunk's
#: records decompress to more than this many times their compressed bytes
ZSTD_MAX_RATIO = 32768
_CHUNK_OPCODE = 0x06
#: decoded bytes a content hash may hold to decode a table once instead of once per column
CONTENT_HASH_MEMORY = 256 << 20


class LogError(ValueError):
    """A log that cannot be read as an smcbench log; the message names the file."""


class LogReader:
    """An open smcbench log: its metadata, its tables, and their columns.

    ``LogReader(path).table("/obs")`` returns the observation columns without touching the
    chunks that hold truth.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._fail_if(not self.path.is_file(), "no such file")
        self._fail_if(self.path.stat().st_size == 0, "empty file")
        self._check_crcs()
        try:
            with open(self.path, "rb") as f:
                reader = self._reader(f)
                header = reader.get_header()
                summary = reader.get_summary()
                metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
                if summary is not None:
                    self._chunks = self._check_chunks(f, summary)
        except LogError:
            raise
        except Exception as exc:  # the mcap library raises many kinds; all mean "bad file"
            raise self._error(f"not a readable MCAP file ({_short(exc)})") from None
        self._fail_if(header.profile != PROFILE, f"not an smcbench log (profile {header.profile!r})")
        self._fail_if(summary is None, "MCAP file has no summary section (truncated?)")
        self._fail_if("smcbench" not in metadata, "smcbench metadata record missing")
        self.metadata: dict[str, str] = metadata["smcbench"]
        self.library = header.library
        self._channels = {}
        for ch in summary.channels.values():
            sc = summary.schemas.get(ch.schema_id)
            self._fail_if(sc is None or sc.encoding != "protobuf" or ch.message_encoding != "protobuf",
                          f"channel {ch.topic!r} is not a protobuf batch channel")
            try:
                cols = columns_from_json(ch.metadata.get("columns", ""))
                check_schema(sc.data, sc.name, cols)
            except WireError as exc:
                raise self._error(f"channel {ch.topic!r}: {exc}") from None
            self._channels[ch.topic] = (ch.id, cols)
        if "rows" in self.metadata:            # every declared row count, bounded up front
            for topic in self.topics:
                self.rows(topic)
        self.message_counts = {ch.topic: summary.statistics.channel_message_counts.get(ch.id, 0)
                               for ch in summary.channels.values()} if summary.statistics else {}

    def _check_crcs(self) -> None:
        """Check the data-section and summary CRCs of the footer and DataEnd records.

        The mcap reader checks each chunk's CRC, but not the records around the chunks (channel
        and schema records of the summary, metadata): a flipped bit there could rename a table
        or change the spec silently.  Our writer always stores both CRCs.
        """
        magic = b"\x89MCAP0\r\n"
        n = self.path.stat().st_size
        with open(self.path, "rb") as f:
            self._fail_if(n < 2 * len(magic) + 29 + 13, "not an MCAP file (too short; truncated?)")
            head = f.read(8)
            f.seek(n - 8 - 29)
            tail = f.read(29 + 8)
            self._fail_if(head != magic or tail[-8:] != magic,
                          "not an MCAP file (missing magic; truncated?)")
            self._fail_if(tail[0] != 0x02, "MCAP footer missing (truncated?)")
            summary_start, _, summary_crc = struct.unpack_from("<QQI", tail, 9)
            foot = n - 8 - 29
            self._fail_if(summary_start == 0 or summary_start > foot,
                          "MCAP file has no summary section (truncated?)")
            self._fail_if(summary_crc == 0 or _crc32(f, summary_start, n - 8 - 4) != summary_crc,
                          "summary section CRC mismatch (corrupted)")
            end = summary_start - 13
            self._fail_if(end < 8, "MCAP data end record missing")
            f.seek(end)
            data_end = f.read(13)
            self._fail_if(data_end[0] != 0x0F, "MCAP data end record missing")
            (data_crc,) = struct.unpack_from("<I", data_end, 9)
            self._fail_if(data_crc == 0 or _crc32(f, 0, end) != data_crc,
                          "data section CRC mismatch (corrupted)")
        self._data_end = end

    def _reader(self, f) -> SeekingReader:
        # no record can be longer than the file: a declared length beyond it fails before
        # anything is allocated for it
        return SeekingReader(f, validate_crcs=True, record_size_limit=self.path.stat().st_size)

    def _check_chunks(self, f, summary) -> dict[int, list[int]]:
        """Check every chunk's declared sizes before any chunk is read or decompressed.

        A chunk's record must lie inside the data section and agree with its index; its
        uncompressed size must fit what its compressed bytes can hold (``ZSTD_MAX_RATIO``) and
        the writer's largest chunk (``MAX_CHUNK_BYTES``); the zstd frame's own content size, if
        it declares one, must be that size.  Returns channel id -> uncompressed sizes of the
        chunks holding its messages (what bounds a table's rows).
        """
        # without chunk indexes mcap falls back to reading the file linearly, chunks unchecked
        self._fail_if(summary.channels and not summary.chunk_indexes,
                      "MCAP summary has no chunk index (not written by smcbench)")
        per_channel: dict[int, list[int]] = {}
        for ci in summary.chunk_indexes:
            at = ci.chunk_start_offset
            where = f"chunk at byte {at}"
            self._fail_if(at < 8 or at + ci.chunk_length > self._data_end or ci.chunk_length < 9 + 40,
                          f"{where} lies outside the data section")
            f.seek(at)
            head = f.read(9 + 32)
            opcode, length, _, _, usize, _, clen = struct.unpack_from("<BQQQQII", head)
            self._fail_if(opcode != _CHUNK_OPCODE or length != ci.chunk_length - 9 or clen > 16,
                          f"{where} is not the chunk its index describes")
            compression = f.read(clen)
            (records,) = struct.unpack("<Q", f.read(8))
            self._fail_if(9 + 32 + clen + 8 + records != ci.chunk_length
                          or records != ci.compressed_size or usize != ci.uncompressed_size
                          or compression != ci.compression.encode(),
                          f"{where} is not the chunk its index describes")
            if compression == b"zstd":
                bound = min(MAX_CHUNK_BYTES, ZSTD_MAX_RATIO * records)
            elif compression == b"":
                bound = records
            else:
                raise self._error(f"{where} uses compression {compression[:16]!r}, expected zstd")
            self._fail_if(usize > bound, f"{where} declares {usize} uncompressed bytes from "
                                         f"{records} compressed, at most {bound}")
            if compression == b"zstd":
                try:
                    declared = zstandard.frame_content_size(f.read(min(records, 18)))
                except zstandard.ZstdError:
                    raise self._error(f"{where} does not hold a zstd frame") from None
                self._fail_if(declared not in (-1, usize),
                              f"{where}'s zstd frame declares {declared} bytes, the chunk {usize}")
            for channel_id in ci.message_index_offsets:
                per_channel.setdefault(channel_id, []).append(usize)
        return per_channel

    # -- errors --------------------------------------------------------------------------------
    def _error(self, msg: str) -> LogError:
        return LogError(f"{self.path}: {msg}")

    def _fail_if(self, cond: bool, msg: str) -> None:
        if cond:
            raise self._error(msg)

    # -- access --------------------------------------------------------------------------------
    @property
    def topics(self) -> list[str]:
        return sorted(self._channels)

    def columns(self, topic: str) -> list[Column]:
        self._fail_if(topic not in self._channels, f"no table {topic!r} in this log")
        return self._channels[topic][1]

    def spec(self) -> dict:
        try:
            spec = json.loads(self.metadata["spec"])
        except (KeyError, ValueError):
            raise self._error("metadata holds no valid dataset spec") from None
        if not isinstance(spec, dict):
            raise self._error("metadata holds no valid dataset spec (not an object)")
        return spec

    def n_steps(self) -> int:
        """Steps of the split as the writer recorded them (0 if not recorded)."""
        text = self.metadata.get("n_steps", "0")
        if not text.isdigit() or len(text) > 18:
            raise self._error(f"metadata field 'n_steps' is not a step count ({text[:40]!r})")
        return int(text)

    def batches(self, topic: str) -> Iterator[tuple[int, list[np.ndarray]]]:
        """Yield ``(first_row, arrays)`` per batch of one table, in row order, one chunk at a time.

        The arrays are read-only views of the decompressed chunk; memory stays one chunk
        whatever the table's length.
        """
        cols = self.columns(topic)
        expected = 0
        try:
            with open(self.path, "rb") as f:
                reader = self._reader(f)
                # log-time order (batches' log times increase with their first row) reads one
                # chunk at a time; mcap's file order (log_time_order=False) queues every chunk's
                # messages before yielding the first one: the whole table in memory.
                for _, channel, message in reader.iter_messages(topics=[topic], log_time_order=True):
                    offset, count, arrays = decode(message.data, cols, max_rows=BATCH_ROWS)
                    if offset != expected:
                        raise WireError(f"batch at row {offset} follows row {expected}")
                    expected += count
                    yield offset, arrays
        except LogError:
            raise
        except WireError as exc:
            raise self._error(f"table {topic!r}: {exc}") from None
        except Exception as exc:
            raise self._error(f"corrupted data in table {topic!r} ({_short(exc)})") from None
        rows = self.rows(topic)
        self._fail_if(rows is not None and rows != expected,
                      f"table {topic!r} holds {expected} rows, its metadata says {rows}")

    def rows(self, topic: str) -> int | None:
        """Row count of a table as the writer recorded it (None for logs before format 3)."""
        try:
            rows = json.loads(self.metadata["rows"])
        except KeyError:
            return None
        except ValueError:
            raise self._error("metadata field 'rows' is not valid JSON") from None
        if not isinstance(rows, dict) or topic not in rows or not isinstance(rows[topic], int) \
                or isinstance(rows[topic], bool):
            raise self._error(f"metadata field 'rows' lacks table {topic!r}")
        n = rows[topic]
        self._fail_if(n < 0, f"metadata says table {topic!r} holds {n} rows")
        cap = self._row_capacity(topic)
        self._fail_if(n > cap, f"metadata says table {topic!r} holds {n if n < 10**18 else 'over 10**18'} "
                               f"rows, its chunks hold at most {cap}")
        return n

    def _row_capacity(self, topic: str) -> int:
        """The most rows a table's chunks can hold: per chunk, a batch of at most
        ``BATCH_ROWS`` rows whose bytes fit the chunk's (bounded) uncompressed size."""
        channel_id, cols = self._channels[topic]
        row_bytes = sum(np.dtype(c.dtype).itemsize * c.width for c in cols)
        sizes = self._chunks.get(channel_id, [])
        if row_bytes == 0:
            return BATCH_ROWS * len(sizes)
        return sum(min(BATCH_ROWS, size // row_bytes) for size in sizes)

    def table(self, topic: str) -> dict[str, np.ndarray]:
        """Decode every batch of one table into contiguous arrays.

        With the row count recorded by the writer, each column is allocated once and filled
        batch by batch: peak memory is the arrays plus one chunk.
        """
        cols = self.columns(topic)
        rows = self.rows(topic)
        if rows is None:
            parts: list[list[np.ndarray]] = [[] for _ in cols]
            for _, arrays in self.batches(topic):
                for p, a in zip(parts, arrays):
                    p.append(a)
            out = {c.name: (np.concatenate(p) if len(p) > 1 else p[0].copy()) if p else
                   np.empty((0,) + c.shape, dtype=c.dtype) for c, p in zip(cols, parts)}
        else:
            out = {c.name: np.empty((rows,) + c.shape, dtype=c.dtype) for c in cols}
            for offset, arrays in self.batches(topic):
                self._fail_if(offset + (len(arrays[0]) if arrays else 0) > rows,
                              f"table {topic!r} holds more rows than its metadata says ({rows})")
                for c, a in zip(cols, arrays):
                    out[c.name][offset:offset + len(a)] = a
        lengths = {a.shape[0] for a in out.values()}
        self._fail_if(len(lengths) > 1, f"table {topic!r}: columns of unequal length")
        return out

    def content_hash(self, topics: Iterable[str] | None = None,
                     memory: int = CONTENT_HASH_MEMORY) -> str:
        """:func:`~smcbench.logs.writer.table_hash` of the decoded tables, in bounded memory.

        The hash covers each column's bytes in turn.  A table whose chunks decompress to at
        most ``memory`` bytes (as their checked sizes declare) is decoded once and held while
        its columns are hashed; a larger one is decoded once per column, one chunk in memory
        at a time.  Either way memory stays below ``memory`` plus one chunk.
        """
        h = hashlib.sha256()
        for topic in sorted(self.topics if topics is None else topics):
            cols = self.columns(topic)
            rows = self.rows(topic)
            held = None
            if sum(self._chunks.get(self._channels[topic][0], [])) <= memory:
                held = [arrays for _, arrays in self.batches(topic)]
            if rows is None:
                rows = sum(len(a[0]) if a else 0 for a in
                           (held if held is not None else (a for _, a in self.batches(topic))))
            for i, c in enumerate(cols):
                shape = (rows,) + c.shape
                h.update(f"{topic}\0{c.name}\0{c.dtype}\0{shape}\0".encode())
                for arrays in held if held is not None else (a for _, a in self.batches(topic)):
                    h.update(np.ascontiguousarray(arrays[i]).data)
        return h.hexdigest()


def _crc32(f, start: int, stop: int, block: int = 1 << 20) -> int:
    """CRC-32 of bytes ``start:stop`` of an open file, read in blocks (bounded memory)."""
    f.seek(start)
    crc, left = 0, stop - start
    while left > 0:
        data = f.read(min(block, left))
        if not data:
            break
        crc = zlib.crc32(data, crc)
        left -= len(data)
    return crc


def _short(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
    return text[:160]
