"""Serialize many ROS 2 messages of one fixed layout at once (CDR, little-endian).

When every message of a topic has the same shape (the same strings, the same array lengths),
each field sits at the same offset in every message: the messages are one ``(n, size)`` byte
matrix whose columns are filled field by field, with no per-message Python.  Offsets follow
CDR: after the 4-byte encapsulation header, each primitive is aligned to its size.
"""
from __future__ import annotations

import numpy as np

#: the encapsulation header of little-endian plain CDR
CDR_LE = b"\x00\x01\x00\x00"


class FixedLayout:
    """Messages of one layout, built field by field (call in the definition's field order)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.size = 0                                   # bytes after the header
        self.parts: list[tuple[int, np.ndarray]] = []   # (offset, (n, k) bytes)

    def _align(self, a: int) -> None:
        self.size += (-self.size) % a

    def _put(self, values: np.ndarray, dtype: str, align: bool = True) -> None:
        dt = np.dtype(dtype)
        if align:
            self._align(dt.itemsize)
        v = np.ascontiguousarray(np.broadcast_to(np.asarray(values, dt),
                                                 (self.n,) + np.shape(values)[1:]).reshape(self.n, -1))
        raw = v.view(np.uint8).reshape(self.n, -1)
        self.parts.append((self.size, raw))
        self.size += raw.shape[1]

    def scalar(self, values, dtype: str) -> "FixedLayout":
        """One primitive per message (``values``: (n,) or a constant)."""
        arr = np.asarray(values, dtype)
        self._put(np.broadcast_to(arr, (self.n,))[:, None], dtype)
        return self

    def sequence(self, values, dtype: str) -> "FixedLayout":
        """A ``T[]`` of the same length in every message (``values``: (n, k))."""
        v = np.asarray(values, dtype).reshape(self.n, -1)
        self.scalar(v.shape[1], "<u4")
        if v.shape[1]:
            self._put(v, dtype)
        return self

    def string(self, text: str) -> "FixedLayout":
        """The same string in every message (length with its terminating NUL, then the bytes)."""
        data = text.encode() + b"\0"
        self.scalar(len(data), "<u4")
        self._put(np.frombuffer(data, np.uint8)[None, :].repeat(self.n, 0), "u1", align=False)
        return self

    def strings(self, texts: list[str]) -> "FixedLayout":
        """The same ``string[]`` in every message."""
        self.scalar(len(texts), "<u4")
        for text in texts:
            self.string(text)
        return self

    def header(self, stamp_ns: np.ndarray, frame: str) -> "FixedLayout":
        """``std_msgs/Header``: the stamp (sec, nanosec) and the frame id."""
        stamp_ns = np.asarray(stamp_ns, np.int64)
        self.scalar(stamp_ns // 1_000_000_000, "<i4").scalar(stamp_ns % 1_000_000_000, "<u4")
        return self.string(frame)

    def messages(self) -> np.ndarray:
        """The serialized messages, ``(n, 4 + size)`` bytes, header first."""
        out = np.zeros((self.n, 4 + self.size), np.uint8)
        out[:, :4] = np.frombuffer(CDR_LE, np.uint8)
        for offset, raw in self.parts:
            out[:, 4 + offset:4 + offset + raw.shape[1]] = raw
        return out
