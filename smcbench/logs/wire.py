"""Columnar batches as protobuf messages whose fields are packed arrays.

A batch of ``count`` rows is one protobuf (proto3) message::

    message <Table> {
      fixed64 offset = 1;             // index of the batch's first row in the table
      fixed64 count  = 2;             // number of rows in the batch
      repeated double motor = 3;      // one packed field per column, row-major
      ...
    }

For fixed-width scalar types (double, float, sfixed64, sfixed32, fixed32, fixed64) a packed
repeated field is its tag, a varint byte length, and then exactly the little-endian array: so
numpy writes and reads it with ``tobytes`` / ``frombuffer`` at the speed of a raw layout, while
any protobuf decoder (Foxglove's included) understands it.  ``uint8`` columns are ``bytes``
fields.  Column shapes beyond the row axis are carried in the channel metadata.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from google.protobuf import descriptor_pb2

_FD = descriptor_pb2.FieldDescriptorProto

#: numpy dtype -> (protobuf field type, protobuf type name)
PROTO_TYPES = {
    "float64": (_FD.TYPE_DOUBLE, "double"),
    "float32": (_FD.TYPE_FLOAT, "float"),
    "int64": (_FD.TYPE_SFIXED64, "sfixed64"),
    "int32": (_FD.TYPE_SFIXED32, "sfixed32"),
    "uint64": (_FD.TYPE_FIXED64, "fixed64"),
    "uint32": (_FD.TYPE_FIXED32, "fixed32"),
    "uint8": (_FD.TYPE_BYTES, "bytes"),
}
_BY_PROTO = {v[0]: k for k, v in PROTO_TYPES.items()}
FIRST_COLUMN_FIELD = 3
#: bounds on a column description read from a file: dimensions of a row, and bytes of a row
MAX_ROW_DIMS = 8
MAX_ROW_BYTES = 32 << 20


class WireError(ValueError):
    """A batch or schema that does not follow the layout above."""


@dataclass(frozen=True)
class Column:
    """One column of a table: name, numpy dtype name, and the shape of one row."""

    name: str
    dtype: str
    shape: tuple[int, ...]

    @property
    def width(self) -> int:
        return math.prod(self.shape)   # exact (no int64 overflow for a hostile shape)

    def to_json(self) -> dict:
        return {"name": self.name, "dtype": self.dtype, "shape": list(self.shape)}


def columns_of(table: dict[str, np.ndarray]) -> list[Column]:
    """Describe a table's columns; all columns must have the same number of rows."""
    cols, rows = [], None
    for name, arr in table.items():
        arr = np.asarray(arr)
        dtype = "uint8" if arr.dtype == np.bool_ else arr.dtype.name
        if dtype not in PROTO_TYPES:
            raise WireError(f"column {name!r}: dtype {arr.dtype} has no packed protobuf encoding")
        if arr.ndim == 0:
            raise WireError(f"column {name!r}: a column needs a row axis")
        if rows is None:
            rows = arr.shape[0]
        elif arr.shape[0] != rows:
            raise WireError(f"column {name!r} has {arr.shape[0]} rows, expected {rows}")
        cols.append(Column(name, dtype, tuple(int(s) for s in arr.shape[1:])))
    return cols


def columns_to_json(cols: list[Column]) -> str:
    return json.dumps([c.to_json() for c in cols], separators=(",", ":"))


def columns_from_json(text: str) -> list[Column]:
    try:
        raw = json.loads(text)
        cols = [Column(str(c["name"]), str(c["dtype"]), tuple(int(s) for s in c["shape"]))
                for c in raw]
    except (ValueError, KeyError, TypeError) as exc:
        raise WireError(f"malformed column description ({exc})") from None
    for c in cols:
        if c.dtype not in PROTO_TYPES or any(s < 0 for s in c.shape) or len(c.shape) > MAX_ROW_DIMS:
            raise WireError(f"column {c.name[:40]!r}: unsupported dtype or shape {c.dtype[:20]}"
                            f"{c.shape if len(c.shape) <= MAX_ROW_DIMS else '(...)'}")
        if c.width * np.dtype(c.dtype).itemsize > MAX_ROW_BYTES:
            raise WireError(f"column {c.name[:40]!r}: a row of {c.width} x {c.dtype} exceeds "
                            f"{MAX_ROW_BYTES} bytes")
    return cols


# -- schema ------------------------------------------------------------------------------------
def schema(package: str, message: str, cols: list[Column]) -> bytes:
    """Serialized ``FileDescriptorSet`` of the batch message (MCAP schema encoding "protobuf")."""
    msg = descriptor_pb2.DescriptorProto(name=message)
    msg.field.add(name="offset", number=1, type=_FD.TYPE_FIXED64, label=_FD.LABEL_OPTIONAL)
    msg.field.add(name="count", number=2, type=_FD.TYPE_FIXED64, label=_FD.LABEL_OPTIONAL)
    for i, col in enumerate(cols):
        ftype = PROTO_TYPES[col.dtype][0]
        label = _FD.LABEL_OPTIONAL if ftype == _FD.TYPE_BYTES else _FD.LABEL_REPEATED
        msg.field.add(name=col.name, number=FIRST_COLUMN_FIELD + i, type=ftype, label=label)
    fdp = descriptor_pb2.FileDescriptorProto(
        name=f"{package.replace('.', '/')}/{message}.proto", package=package, syntax="proto3")
    fdp.message_type.append(msg)
    fds = descriptor_pb2.FileDescriptorSet(file=[fdp])
    return fds.SerializeToString(deterministic=True)


def check_schema(data: bytes, message: str, cols: list[Column]) -> None:
    """Check that a schema declares exactly the fields and types of ``cols``."""
    try:
        fds = descriptor_pb2.FileDescriptorSet.FromString(data)
    except Exception:  # protobuf raises DecodeError and others
        raise WireError("schema is not a protobuf FileDescriptorSet") from None
    found = [m for f in fds.file for m in f.message_type if m.name == message.split(".")[-1]]
    if len(found) != 1:
        raise WireError(f"schema does not define message {message!r}")
    fields = {f.number: f for f in found[0].field}
    if set(fields) != set(range(1, FIRST_COLUMN_FIELD + len(cols))):
        raise WireError(f"schema of {message!r} has fields {sorted(fields)}, expected columns "
                        f"{[c.name for c in cols]}")
    for i, col in enumerate(cols):
        f = fields[FIRST_COLUMN_FIELD + i]
        if f.name != col.name or _BY_PROTO.get(f.type) != col.dtype:
            raise WireError(f"schema field {f.name!r} of {message!r} declares type {f.type}, "
                            f"channel declares {col.name!r} as {col.dtype}")


# -- messages ----------------------------------------------------------------------------------
def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def encode(offset: int, arrays: list[np.ndarray]) -> bytes:
    """One batch message: header fields, then each array as a packed little-endian field."""
    count = arrays[0].shape[0] if arrays else 0
    parts = [b"\x09", np.uint64(offset).astype("<u8").tobytes(),
             b"\x11", np.uint64(count).astype("<u8").tobytes()]
    for i, arr in enumerate(arrays):
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        raw = np.ascontiguousarray(arr, dtype=arr.dtype.newbyteorder("<")).tobytes()
        parts += [_varint(((FIRST_COLUMN_FIELD + i) << 3) | 2), _varint(len(raw)), raw]
    return b"".join(parts)


def _read_varint(buf: bytes, pos: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(buf) or shift > 63:
            raise WireError("truncated or malformed varint in batch message")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7


def decode(buf: bytes, cols: list[Column], max_rows: int | None = None) -> tuple[int, int, list[np.ndarray]]:
    """Parse one batch message into (offset, count, arrays), checking every length.

    Every declared size is checked before use: field lengths against the message, the row
    count against ``max_rows`` and each column's bytes against ``count`` rows of its shape.
    """
    pos, fields = 0, {}
    while pos < len(buf):
        key, pos = _read_varint(buf, pos)
        number, wire = key >> 3, key & 7
        if wire == 1:
            if pos + 8 > len(buf):
                raise WireError("truncated fixed64 field in batch message")
            fields[number] = buf[pos:pos + 8]
            pos += 8
        elif wire == 2:
            length, pos = _read_varint(buf, pos)
            if pos + length > len(buf):
                raise WireError(f"field {number} runs past the end of the batch message")
            fields[number] = (pos, length)
            pos += length
        else:
            raise WireError(f"unexpected wire type {wire} for field {number}")
    if 1 not in fields or 2 not in fields or isinstance(fields[1], tuple) or isinstance(fields[2], tuple):
        raise WireError("batch message lacks its offset/count header")
    offset = int(np.frombuffer(fields[1], "<u8")[0])
    count = int(np.frombuffer(fields[2], "<u8")[0])
    if max_rows is not None and count > max_rows:
        raise WireError(f"batch declares {count} rows, at most {max_rows} per batch")
    arrays = []
    for i, col in enumerate(cols):
        field = fields.get(FIRST_COLUMN_FIELD + i, (0, 0))
        if not isinstance(field, tuple):
            raise WireError(f"column {col.name!r} is not a length-delimited field")
        start, length = field
        dtype = np.dtype(col.dtype).newbyteorder("<")
        if length != count * col.width * dtype.itemsize:
            raise WireError(f"column {col.name!r} holds {length} bytes, expected "
                            f"{count} rows x {col.width} x {dtype.itemsize}")
        arr = np.frombuffer(buf, dtype=dtype, count=count * col.width, offset=start)
        arrays.append(arr.reshape((count,) + col.shape))
    return offset, count, arrays
