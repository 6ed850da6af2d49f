"""The declared format of the messages between the evaluator and a method's process.

A message is ``MAGIC``, the length of a JSON header (8 bytes, little-endian), the header, and
then one ``.npy`` blob per array the header lists under ``"arrays"``, in that order.  Nothing is
ever unpickled: JSON is parsed with :mod:`json`, arrays are read with numpy's ``.npy`` header
parser and ``numpy.frombuffer``, and only plain numeric dtypes are accepted.  The reader of a
reply is told, before it reads a byte, the largest message it will take and which arrays (names,
dtype kinds, exact shapes) it admits: every declared size is checked before it is allocated.
"""
from __future__ import annotations

import io
import json
import struct
from typing import Any, BinaryIO, Callable, Mapping

import numpy as np

MAGIC = b"SMCBENCH-MSG/1\n"
#: dtype kinds an array may have: booleans, integers, unsigned integers, floats
NUMERIC_KINDS = "biuf"
#: bytes of one .npy header at most (numpy's own default limit)
NPY_HEADER_MAX = 10_000


class WireError(ValueError):
    """A message that breaks the declared format; the text says which rule."""


def write_message(f: BinaryIO, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``meta`` (JSON) and ``arrays`` (numeric ndarrays, as .npy blobs) to ``f``."""
    names = list(arrays)
    head = json.dumps({**meta, "arrays": names}, allow_nan=False, separators=(",", ":")).encode()
    f.write(MAGIC + struct.pack("<Q", len(head)) + head)
    for name in names:
        a = np.asarray(arrays[name])
        if a.dtype.kind not in NUMERIC_KINDS:
            raise WireError(f"array {name!r} has dtype {a.dtype}, not a plain number type")
        a = np.ascontiguousarray(a)
        header = np.lib.format.header_data_from_array_1_0(a)
        try:
            np.lib.format.write_array_header_1_0(f, header)
        except ValueError:                       # a header too long for format 1.0
            np.lib.format.write_array_header_2_0(f, header)
        # through f.write, never a.tofile(): the bytes must follow the buffered header in order
        f.write(memoryview(a).cast("B") if a.size else b"")


def _read_exact(f: BinaryIO, n: int, what: str) -> bytes:
    data = f.read(n)
    if len(data) != n:
        raise WireError(f"message ends inside {what}")
    return data


#: ``admit(name, dtype, shape)`` raises to refuse an array before its bytes are read
Admit = Callable[[str, np.dtype, tuple], None]


def read_message(f: BinaryIO, *, max_header: int, admit: Admit | None = None
                 ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read one message: (the JSON header, the arrays by name).

    ``max_header`` bounds the JSON header; ``admit`` sees each array's dtype and shape before
    its bytes are read (the caller bounds sizes there).  Raises :class:`WireError`.
    """
    if _read_exact(f, len(MAGIC), "the magic") != MAGIC:
        raise WireError("not an smcbench message (bad magic)")
    (n,) = struct.unpack("<Q", _read_exact(f, 8, "the header length"))
    if n > max_header:
        raise WireError(f"header of {n} bytes exceeds the limit of {max_header}")
    try:
        meta = json.loads(_read_exact(f, n, "the header").decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise WireError("header is not valid JSON") from None
    if not isinstance(meta, dict):
        raise WireError("header is not a JSON object")
    names = meta.pop("arrays", [])
    if not isinstance(names, list) or not all(isinstance(x, str) for x in names) \
            or len(set(names)) != len(names):
        raise WireError("header field 'arrays' is not a list of distinct names")
    arrays: dict[str, np.ndarray] = {}
    for name in names:
        dtype, shape, fortran = _read_npy_header(f, name)
        if admit is not None:
            admit(name, dtype, shape)
        count = int(np.prod(shape, dtype=np.int64)) if shape else 1
        raw = _read_exact(f, count * dtype.itemsize, f"array {name!r}")
        a = np.frombuffer(raw, dtype=dtype, count=count)
        arrays[name] = a.reshape(shape, order="F" if fortran else "C")
    return meta, arrays


def _read_npy_header(f: BinaryIO, name: str) -> tuple[np.dtype, tuple, bool]:
    try:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f, max_header_size=NPY_HEADER_MAX)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f, max_header_size=NPY_HEADER_MAX)
        else:
            raise ValueError(f"npy version {version}")
    except (ValueError, SyntaxError, TypeError, OverflowError, struct.error, EOFError) as exc:
        raise WireError(f"array {name!r}: malformed .npy header ({str(exc)[:80]})") from None
    dtype = np.dtype(dtype)
    if dtype.kind not in NUMERIC_KINDS or dtype.hasobject or dtype.fields is not None \
            or dtype.subdtype is not None:
        raise WireError(f"array {name!r}: dtype {dtype} is not a plain number type")
    if not all(isinstance(s, int) and s >= 0 for s in shape) or len(shape) > 8:
        raise WireError(f"array {name!r}: bad shape {shape}")
    return dtype, tuple(int(s) for s in shape), bool(fortran)


def read_bytes(data: bytes, **kwargs) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """:func:`read_message` over bytes; trailing bytes after the message are an error."""
    f = io.BytesIO(data)
    out = read_message(f, **kwargs)
    if f.read(1):
        raise WireError("bytes after the end of the message")
    return out
