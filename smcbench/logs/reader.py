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
from mcap.reader import make_reader

from .wire import Column, WireError, check_schema, columns_from_json, decode
from .writer import PROFILE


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
                reader = make_reader(f)
                header = reader.get_header()
                summary = reader.get_summary()
                metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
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
            return json.loads(self.metadata["spec"])
        except (KeyError, ValueError):
            raise self._error("metadata holds no valid dataset spec") from None

    def batches(self, topic: str) -> Iterator[tuple[int, list[np.ndarray]]]:
        """Yield ``(first_row, arrays)`` per batch of one table, in row order, one chunk at a time.

        The arrays are read-only views of the decompressed chunk; memory stays one chunk
        whatever the table's length.
        """
        cols = self.columns(topic)
        expected = 0
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f, validate_crcs=True)
                # log-time order (batches' log times increase with their first row) reads one
                # chunk at a time; mcap's file order (log_time_order=False) queues every chunk's
                # messages before yielding the first one: the whole table in memory.
                for _, channel, message in reader.iter_messages(topics=[topic], log_time_order=True):
                    offset, count, arrays = decode(message.data, cols)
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
        if not isinstance(rows, dict) or topic not in rows or not isinstance(rows[topic], int):
            raise self._error(f"metadata field 'rows' lacks table {topic!r}")
        return rows[topic]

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

    def content_hash(self, topics: Iterable[str] | None = None) -> str:
        """:func:`~smcbench.logs.writer.table_hash` of the decoded tables, in bounded memory.

        The hash covers each column's bytes in turn, so the table is decoded once per column
        (one chunk in memory at a time) instead of being held whole.
        """
        h = hashlib.sha256()
        for topic in sorted(self.topics if topics is None else topics):
            cols = self.columns(topic)
            rows = self.rows(topic)
            if rows is None:
                rows = sum(len(a[0]) if a else 0 for _, a in self.batches(topic))
            for i, c in enumerate(cols):
                shape = (rows,) + c.shape
                h.update(f"{topic}\0{c.name}\0{c.dtype}\0{shape}\0".encode())
                for _, arrays in self.batches(topic):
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
