"""ROS message definitions: the ``.msg`` text a log's schema carries, parsed into field lists.

A ROS 2 MCAP schema (encoding ``ros2msg``) and a ROS 1 connection's ``message_definition`` are
both *concatenated* definitions: the top-level message's fields, then each nested type after a
line of ``=`` signs and a ``MSG: pkg/Name`` line.  Only what the decoder needs is kept: each
field's name, its type (a primitive or a nested ``pkg/Name``) and its array form.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

#: byte size of each fixed-size primitive (``string`` has none; ``time``/``duration`` are ROS 1
#: primitives, read as the nested message :data:`TIME`)
PRIMITIVE_SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2,
                   "uint16": 2, "int32": 4, "uint32": 4, "int64": 8, "uint64": 8,
                   "float32": 4, "float64": 8}
#: numpy dtype (little-endian) of each primitive
PRIMITIVE_DTYPES = {"bool": "u1", "byte": "u1", "char": "i1", "int8": "i1", "uint8": "u1",
                    "int16": "<i2", "uint16": "<u2", "int32": "<i4", "uint32": "<u4",
                    "int64": "<i8", "uint64": "<u8", "float32": "<f4", "float64": "<f8"}
STRING = "string"
#: ROS 1 type names of ROS 2 primitives
ALIASES = {"duration": "builtin_interfaces/Duration", "time": "builtin_interfaces/Time",
           "Header": "std_msgs/Header"}
#: ``builtin_interfaces`` are implied by every ROS 2 definition (never written out)
TIME = "builtin_interfaces/Time"


class MsgDefError(ValueError):
    """A message definition that cannot be parsed; names the type and the line."""


@dataclass(frozen=True)
class FieldDef:
    """One field: ``array`` is None (a scalar), -1 (a sequence) or N (a fixed array of N)."""

    name: str
    type: str
    array: int | None = None

    @property
    def primitive(self) -> bool:
        return self.type in PRIMITIVE_SIZES or self.type == STRING


def normal_type(name: str, package: str) -> str:
    """``pkg/msg/Name`` and ``Name`` (same package) as ``pkg/Name``."""
    name = ALIASES.get(name, name)
    name = re.sub(r"<=\d+$", "", name)                      # bounded string
    if name in PRIMITIVE_SIZES or name == STRING or name == "wstring":
        return name
    parts = name.split("/")
    if len(parts) == 1:
        return f"{package}/{parts[0]}"
    return f"{parts[0]}/{parts[-1]}"


_FIELD = re.compile(r"^(?P<type>[A-Za-z_][\w/]*(?:<=\d+)?)(?P<array>\[(?P<size><=)?(?P<n>\d*)\])?"
                    r"\s+(?P<name>[A-Za-z_]\w*)(?P<rest>.*)$")


def parse_fields(package: str, text: str, where: str) -> list[FieldDef]:
    """The fields of one message's definition text (constants and comments left out)."""
    out = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD.match(line)
        if m is None:
            raise MsgDefError(f"{where}: cannot read the definition line {line!r:.80}")
        if m["rest"].lstrip().startswith("="):             # a constant, not a field
            continue
        array = None
        if m["array"]:
            array = int(m["n"]) if m["n"] and not m["size"] else -1
        out.append(FieldDef(m["name"], normal_type(m["type"], package), array))
    return out


def parse_definitions(schema_name: str, text: str) -> dict[str, list[FieldDef]]:
    """Every message type of a concatenated definition: ``pkg/Name`` -> its fields.

    The first block is ``schema_name`` itself; ``builtin_interfaces/Time`` and ``Duration`` are
    always known (ROS 2 leaves them out).
    """
    top = normal_type(schema_name, schema_name.split("/")[0])
    defs: dict[str, list[FieldDef]] = {
        TIME: [FieldDef("sec", "int32"), FieldDef("nanosec", "uint32")],
        "builtin_interfaces/Duration": [FieldDef("sec", "int32"), FieldDef("nanosec", "uint32")],
    }
    blocks = re.split(r"^={3,}\s*$", text, flags=re.MULTILINE)
    for i, block in enumerate(blocks):
        name = top
        m = re.search(r"^MSG:\s*(\S+)\s*$", block, flags=re.MULTILINE)
        if m:
            name = normal_type(m.group(1), m.group(1).split("/")[0])
            block = block[:m.start()] + block[m.end():]
        elif i > 0:
            raise MsgDefError(f"schema {schema_name}: block {i} has no 'MSG: pkg/Name' line")
        defs[name] = parse_fields(name.split("/")[0], block, f"schema {schema_name} ({name})")
    return defs
