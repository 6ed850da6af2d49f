"""Read the raw messages of chosen channels of an MCAP file a chunk at a time, not a record at a time.

The ``mcap`` library parses every record in Python (about 0.4 ms per thousand messages here):
for a recorded log of millions of small messages that is the whole cost of an import.  An
indexed MCAP file says where each message is: each chunk is followed by one *message index*
per channel, the (log time, offset) of each of its messages in the decompressed chunk.  So a
chunk is read and decompressed once, its indexes parsed as one numpy array each, and every
message's header and payload located by array arithmetic.  The chunk's CRC is checked when
the file records one.

A file this cannot read so (no summary, a chunk without message indexes, messages outside
chunks, counts that disagree with the statistics) gets None: the caller then falls back to the
``mcap`` library's reader.
"""
from __future__ import annotations

import struct
import zlib
from typing import BinaryIO

import numpy as np

OP_CHUNK, OP_MESSAGE, OP_MESSAGE_INDEX = 0x06, 0x05, 0x07
#: a Message record's fixed part: opcode, length, channel id, sequence, log and publish time
MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8


def _decompress(kind: str, data: bytes, size: int) -> bytes:
    if kind == "":
        return data
    if kind == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if kind == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    raise ValueError(f"unknown chunk compression {kind!r}")


def _chunk_records(f: BinaryIO, index) -> tuple[np.ndarray, int]:
    """The decompressed records of one chunk (uint8) and its declared CRC."""
    f.seek(index.chunk_start_offset)
    raw = f.read(index.chunk_length)
    if len(raw) != index.chunk_length or raw[0] != OP_CHUNK:
        raise ValueError(f"no chunk at offset {index.chunk_start_offset}")
    pos = 1 + 8 + 8 + 8 + 8
    crc = struct.unpack_from("<I", raw, pos)[0]
    pos += 4
    n = struct.unpack_from("<I", raw, pos)[0]
    pos += 4 + n
    size = struct.unpack_from("<Q", raw, pos)[0]
    pos += 8
    try:
        data = _decompress(index.compression, raw[pos:pos + size], index.uncompressed_size)
    except ValueError:
        raise
    except Exception as exc:     # zstandard's and lz4's own error classes
        raise ValueError(f"chunk at offset {index.chunk_start_offset} does not decompress "
                         f"({exc})") from None
    if len(data) != index.uncompressed_size:
        raise ValueError(f"chunk at offset {index.chunk_start_offset} decompresses to "
                         f"{len(data)} bytes, its index says {index.uncompressed_size}")
    if crc and zlib.crc32(data) != crc:
        raise ValueError(f"chunk at offset {index.chunk_start_offset}: CRC mismatch")
    return np.frombuffer(data, np.uint8), crc


def _gather_u(buf: np.ndarray, pos: np.ndarray, nbytes: int, dtype: str) -> np.ndarray:
    return np.ascontiguousarray(buf[pos[:, None] + np.arange(nbytes)]).view(dtype).ravel()


def read_channels(f: BinaryIO, summary, channel_ids: dict[int, str]
                  ) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | None:
    """Per topic: (log times, payload bytes concatenated, payload lengths), in file order; or
    None if the file is not fully indexed (see the module)."""
    wanted = set(channel_ids)
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    indexed = {cid: 0 for cid in wanted}
    parts: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {c: [] for c in wanted}
    for index in chunks:
        present = wanted & set(index.message_index_offsets)
        if not present:
            continue
        records, _ = _chunk_records(f, index)
        f.seek(index.chunk_start_offset + index.chunk_length)
        block = f.read(index.message_index_length)
        base = index.chunk_start_offset + index.chunk_length
        for cid in sorted(present):
            at = index.message_index_offsets[cid] - base
            if block[at] != OP_MESSAGE_INDEX:
                return None
            n_bytes = struct.unpack_from("<I", block, at + 1 + 8 + 2)[0]
            pairs = np.frombuffer(block, "<u8", n_bytes // 8, at + 1 + 8 + 2 + 4).reshape(-1, 2)
            offset = np.sort(pairs[:, 1].astype(np.int64))          # file order in the chunk
            if len(offset) == 0:
                continue
            if offset[-1] + MESSAGE_HEAD > len(records) or (records[offset] != OP_MESSAGE).any():
                raise ValueError(f"chunk at offset {index.chunk_start_offset}: a message index "
                                 f"of channel {cid} points at no message")
            length = _gather_u(records, offset + 1, 8, "<u8").astype(np.int64)
            channel = _gather_u(records, offset + 9, 2, "<u2")
            if (channel != cid).any() or (offset + 9 + length > len(records)).any():
                raise ValueError(f"chunk at offset {index.chunk_start_offset}: a message index "
                                 f"of channel {cid} names another channel's message")
            log_time = _gather_u(records, offset + 15, 8, "<u8").astype(np.int64)
            start, size = offset + MESSAGE_HEAD, length - (MESSAGE_HEAD - 9)
            # the payloads as one run of bytes: position of each byte in the chunk's records
            first = np.repeat(start - np.concatenate([[0], np.cumsum(size)[:-1]]), size)
            payload = records[first + np.arange(int(size.sum()))]
            parts[cid].append((log_time, payload, size))
            indexed[cid] += len(offset)
    stats = summary.statistics
    if stats is None or any(stats.channel_message_counts.get(c, 0) != indexed[c] for c in wanted):
        return None
    out = {}
    for cid, topic in channel_ids.items():
        p = parts[cid]
        out[topic] = (np.concatenate([x[0] for x in p]) if p else np.zeros(0, np.int64),
                      np.concatenate([x[1] for x in p]) if p else np.zeros(0, np.uint8),
                      np.concatenate([x[2] for x in p]) if p else np.zeros(0, np.int64))
    return out
