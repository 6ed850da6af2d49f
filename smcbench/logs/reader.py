"""Read smcbench MCAP logs back into numpy arrays, table by table, with strict checks.

Every problem a user can cause (a missing, truncated or corrupted file, a file from another
program, a schema that disagrees with its channel) surfaces as one :class:`LogError` whose
message names the file.
"""
from __future__ import annotations

import json
import mmap
import os
import struct
import zlib
from pathlib import Path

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
        with open(self.path, "rb") as f:
            with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
                n = len(buf)
                self._fail_if(n < 2 * len(magic) + 29 + 13 or buf[:8] != magic or buf[n - 8:] != magic,
                              "not an MCAP file (missing magic; truncated?)")
                foot = n - 8 - 29
                self._fail_if(buf[foot] != 0x02, "MCAP footer missing (truncated?)")
                summary_start, _, summary_crc = struct.unpack_from("<QQI", buf, foot + 9)
                self._fail_if(summary_start == 0 or summary_start > foot - 0,
                              "MCAP file has no summary section (truncated?)")
                self._fail_if(summary_crc == 0 or zlib.crc32(buf[summary_start:n - 8 - 4]) != summary_crc,
                              "summary section CRC mismatch (corrupted)")
                end = summary_start - 13
                self._fail_if(end < 8 or buf[end] != 0x0F, "MCAP data end record missing")
                (data_crc,) = struct.unpack_from("<I", buf, end + 9)
                self._fail_if(data_crc == 0 or zlib.crc32(buf[:end]) != data_crc,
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

    def table(self, topic: str) -> dict[str, np.ndarray]:
        """Decode every batch of one table into contiguous arrays (one copy, no per-row work)."""
        cols = self.columns(topic)
        parts: list[list[np.ndarray]] = [[] for _ in cols]
        expected = 0
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f, validate_crcs=True)
                for _, channel, message in reader.iter_messages(topics=[topic], log_time_order=False):
                    offset, count, arrays = decode(message.data, cols)
                    if offset != expected:
                        raise WireError(f"batch at row {offset} follows row {expected}")
                    expected += count
                    for p, a in zip(parts, arrays):
                        p.append(a)
        except LogError:
            raise
        except WireError as exc:
            raise self._error(f"table {topic!r}: {exc}") from None
        except Exception as exc:
            raise self._error(f"corrupted data in table {topic!r} ({_short(exc)})") from None
        out = {}
        for c, p in zip(cols, parts):
            out[c.name] = (np.concatenate(p) if len(p) > 1 else p[0].copy()) if p else \
                np.empty((0,) + c.shape, dtype=c.dtype)
        rows = {a.shape[0] for a in out.values()}
        self._fail_if(len(rows) > 1, f"table {topic!r}: columns of unequal length")
        return out


def _short(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
    return text[:160]
