"""Decode fields of many serialized ROS messages at once: one numpy pass per field, not per message.

A topic's messages are concatenated into one byte buffer; the decoder walks the message
definition field by field with one read position per message (an array), so a field costs a
few array operations whatever the number of messages.  Fields of variable size (strings,
sequences) move each message's position by its own length.  Only the fields a map asks for are
read, and the walk stops after the last of them.

Two wire formats: ``cdr`` (ROS 2: a 4-byte encapsulation header, then each primitive aligned
to its size counted from the end of the header; little-endian only) and ``ros1`` (ROS 1: packed,
no header, no alignment).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .msgdef import PRIMITIVE_DTYPES, PRIMITIVE_SIZES, STRING, FieldDef

FLAVORS = ("cdr", "ros1")
#: messages gathered at once where their layouts differ (bounds the index arrays' memory)
GATHER_BLOCK = 1 << 15


class DecodeError(ValueError):
    """Bytes that do not hold what the schema says; names the topic, the field and a message."""


@dataclass(frozen=True)
class Selection:
    """Which elements of a field: one (``index``), a slice, or the scalar itself (all None)."""

    index: int | None = None
    start: int | None = None
    stop: int | None = None
    step: int | None = None

    @property
    def is_slice(self) -> bool:
        return self.index is None and (self.start is not None or self.stop is not None
                                       or self.step is not None)

    def positions(self, count: int | None) -> np.ndarray:
        """Element indices selected from an array of ``count`` elements (None: unknown yet)."""
        if self.index is not None:
            return np.array([self.index], np.int64)
        if not self.is_slice:
            return np.array([0], np.int64)
        stop = self.stop if self.stop is not None else count
        if stop is None:
            raise DecodeError("an open slice [a:] needs an array of known size")
        return np.arange(self.start or 0, stop, self.step or 1, dtype=np.int64)


@dataclass
class Node:
    """The requested fields below one message: leaves (field -> [(request, selection)]),
    nested messages, and elements of message arrays (field -> index -> node)."""

    leaves: dict[str, list[tuple[int, Selection | None]]] = field(default_factory=dict)
    nested: dict[str, "Node"] = field(default_factory=dict)
    items: dict[str, dict[int, "Node"]] = field(default_factory=dict)

    def names(self) -> set[str]:
        return set(self.leaves) | set(self.nested) | set(self.items)


class Payloads:
    """Messages of one topic as one buffer: message ``i`` is ``buf[start[i]:start[i]+length[i]]``."""

    def __init__(self, buf: np.ndarray, length: np.ndarray) -> None:
        self.buf = np.asarray(buf, np.uint8)
        self.length = np.asarray(length, np.int64)
        self.start = np.concatenate([[0], np.cumsum(self.length)[:-1]]).astype(np.int64) \
            if len(self.length) else np.zeros(0, np.int64)
        self.uniform = bool(len(self.length)) and bool((self.length == self.length[0]).all())
        assert int(self.length.sum()) == len(self.buf)

    @classmethod
    def join(cls, chunks: list[bytes]) -> "Payloads":
        """Payloads from one bytes object per message."""
        length = np.fromiter((len(c) for c in chunks), np.int64, len(chunks))
        return cls(np.frombuffer(b"".join(chunks), np.uint8), length)

    def __len__(self) -> int:
        return len(self.length)


class Decoder:
    """Walks one topic's messages of type ``top`` (definitions ``defs``) in wire format ``flavor``."""

    def __init__(self, defs: dict[str, list[FieldDef]], top: str, payloads: Payloads,
                 flavor: str, topic: str) -> None:
        if flavor not in FLAVORS:
            raise ValueError(f"unknown wire format {flavor!r} (known: {', '.join(FLAVORS)})")
        self.defs, self.top, self.p, self.flavor, self.topic = defs, top, payloads, flavor, topic
        self.header = 4 if flavor == "cdr" else 0
        self.end = payloads.start + payloads.length
        self.where = ""
        if flavor == "cdr" and len(payloads):
            short = np.nonzero(payloads.length < 4)[0]
            if len(short):
                raise DecodeError(f"topic {topic}: message {short[0]} has {payloads.length[short[0]]} "
                                  f"bytes, less than a CDR header")
            kind = payloads.buf[payloads.start + 1]
            if np.any((kind & 1) == 0):
                raise DecodeError(f"topic {topic}: big-endian CDR messages are not supported")

    # -- reading ------------------------------------------------------------------------------
    def _align(self, pos: np.ndarray, size: int, rows: np.ndarray | None) -> np.ndarray:
        if self.flavor != "cdr" or size <= 1:
            return pos
        origin = self.p.start + self.header if rows is None else (self.p.start + self.header)[rows]
        return origin + (pos - origin + size - 1) // size * size

    def _bytes(self, pos: np.ndarray, nbytes: int, rows: np.ndarray | None) -> np.ndarray:
        """(n, nbytes) bytes at each message's ``pos`` (checked against its end)."""
        end = self.end if rows is None else self.end[rows]
        over = np.nonzero(pos + nbytes > end)[0]
        if len(over):
            i = int(over[0] if rows is None else rows[over[0]])
            raise DecodeError(f"topic {self.topic}: message {i} ends before field "
                              f"{self.where or '?'} (shorter than its schema {self.top} says)")
        if nbytes == 0:
            return np.zeros((len(pos), 0), np.uint8)
        p = self.p
        if rows is None and p.uniform:
            rel = pos - p.start
            if (rel == rel[0]).all():                       # one layout: a column slice
                r = int(rel[0])
                return p.buf.reshape(len(p), -1)[:, r:r + nbytes]
        out = np.empty((len(pos), nbytes), np.uint8)
        offsets = np.arange(nbytes, dtype=np.int64)
        for a in range(0, len(pos), GATHER_BLOCK):
            out[a:a + GATHER_BLOCK] = p.buf[pos[a:a + GATHER_BLOCK, None] + offsets]
        return out

    def _values(self, pos: np.ndarray, ftype: str, count: int, rows) -> np.ndarray:
        raw = np.ascontiguousarray(self._bytes(pos, count * PRIMITIVE_SIZES[ftype], rows))
        return raw.view(PRIMITIVE_DTYPES[ftype]).reshape(len(pos), count)

    def _u32(self, pos: np.ndarray, rows) -> np.ndarray:
        return self._values(pos, "uint32", 1, rows)[:, 0].astype(np.int64)

    # -- walking ------------------------------------------------------------------------------
    def decode(self, root: Node, n_requests: int) -> list[np.ndarray]:
        """The requested fields as float64 arrays ``(n_messages, width)``, by request index."""
        out: list[np.ndarray | None] = [None] * n_requests
        pos = self.p.start + self.header
        if len(self.p):
            self._walk(self.top, pos, root, full=False, rows=None, out=out, prefix="")
        else:
            self._empty(self.top, root, out)
        return [np.zeros((len(self.p), 0)) if o is None else o for o in out]

    def _empty(self, mtype: str, node: Node, out: list) -> None:
        """Widths of the requested fields when the topic has no message (known selections only)."""
        for name, leaves in node.leaves.items():
            for req, sel in leaves:
                width = 1 if sel is None or not sel.is_slice else len(sel.positions(None))
                out[req] = np.zeros((0, width))
        for child in node.nested.values():
            self._empty("", child, out)
        for items in node.items.values():
            for child in items.values():
                self._empty("", child, out)

    def _walk(self, mtype: str, pos: np.ndarray, node: Node, full: bool,
              rows: np.ndarray | None, out: list, prefix: str) -> np.ndarray:
        fields = self.defs.get(mtype)
        if fields is None:
            raise DecodeError(f"topic {self.topic}: the schema does not define type {mtype}")
        if not fields:                                      # an empty message holds one byte
            return pos + 1
        wanted = node.names()
        last = max((i for i, f in enumerate(fields) if f.name in wanted), default=-1)
        stop = len(fields) if full else last + 1
        for f in fields[:stop]:
            self.where = prefix + f.name
            pos = self._field(f, pos, node, full or f is not fields[last], rows, out, prefix)
        return pos

    def _field(self, f: FieldDef, pos, node: Node, need_end: bool, rows, out, prefix):
        leaves = node.leaves.get(f.name, [])
        if f.primitive:
            return self._primitive(f, pos, leaves, rows, out)
        if f.array is None:
            child = node.nested.get(f.name, Node())
            return self._walk(f.type, pos, child, need_end or not child.names(), rows, out,
                              f"{prefix}{f.name}.")
        count = self._count(f, pos, rows)
        pos = pos + (4 if f.array < 0 else 0)
        items = node.items.get(f.name, {})
        for j, _ in items.items():
            short = np.nonzero(count <= j)[0]
            if len(short):
                raise DecodeError(f"topic {self.topic}: field {prefix}{f.name} has "
                                  f"{count[short[0]]} elements in message {short[0]}, the map "
                                  f"asks for element {j}")
        top = int(count.max(initial=0))
        if not need_end:
            top = max(items, default=-1) + 1
        for j in range(top):                                # one pass per element, all messages
            active = np.nonzero(count > j)[0]
            sub = rows[active] if rows is not None else (None if len(active) == len(pos) else active)
            child = items.get(j, Node())
            new = self._walk(f.type, pos[active], child, True, sub, out, f"{prefix}{f.name}[{j}].")
            pos = pos.copy()
            pos[active] = new
        return pos

    def _count(self, f: FieldDef, pos, rows) -> np.ndarray:
        if f.array is not None and f.array >= 0:
            return np.full(len(pos), f.array, np.int64)
        return self._u32(self._align(pos, 4, rows), rows)

    def _primitive(self, f: FieldDef, pos, leaves, rows, out) -> np.ndarray:
        if f.type == STRING:
            if f.array is None:
                pos = self._align(pos, 4, rows)
                return pos + 4 + self._u32(pos, rows)
            pos = self._align(pos, 4, rows)
            count = self._count(f, pos, rows)
            pos = pos + (4 if f.array < 0 else 0)
            for j in range(int(count.max(initial=0))):
                active = np.nonzero(count > j)[0]
                sub = active if rows is None else rows[active]
                p = self._align(pos[active], 4, sub)
                pos = pos.copy()
                pos[active] = p + 4 + self._u32(p, sub)
            return pos
        size = PRIMITIVE_SIZES[f.type]
        if f.array is None:
            pos = self._align(pos, size, rows)
            for req, _ in leaves:
                out[req] = self._values(pos, f.type, 1, rows).astype(np.float64)
            return pos + size
        if f.array >= 0:
            count = np.full(len(pos), f.array, np.int64)
            start = self._align(pos, size, rows) if f.array > 0 else pos
        else:
            pos = self._align(pos, 4, rows)
            count = self._u32(pos, rows)
            pos = pos + 4
            start = np.where(count > 0, self._align(pos, size, rows), pos)
        for req, sel in leaves:
            out[req] = self._selected(f, start, count, sel, rows)
        return start + count * size

    def _selected(self, f: FieldDef, start, count, sel: Selection | None, rows) -> np.ndarray:
        if sel is None:
            raise DecodeError(f"topic {self.topic}: field {self.where} is an array: select "
                              f"elements, e.g. {self.where}[0] or {self.where}[0:10]")
        if sel.is_slice and sel.stop is None:
            if not (count == count[0]).all():
                raise DecodeError(f"topic {self.topic}: field {self.where} changes length "
                                  f"between messages; give the slice an end")
            sel = Selection(None, sel.start or 0, int(count[0]), sel.step)
        idx = sel.positions(None)
        need = int(idx.max(initial=-1)) + 1
        short = np.nonzero(count < need)[0]
        if len(short):
            raise DecodeError(f"topic {self.topic}: field {self.where} has {count[short[0]]} "
                              f"elements in message {short[0]}, the map asks for element "
                              f"{need - 1}")
        if len(idx) == 0:
            return np.zeros((len(start), 0))
        lo, size = int(idx.min()), PRIMITIVE_SIZES[f.type]
        block = self._values(start + lo * size, f.type, int(idx.max()) - lo + 1, rows)
        return block[:, idx - lo].astype(np.float64)
