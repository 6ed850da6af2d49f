"""Message paths: ``/topic.field.sub[i]`` names numbers inside a topic's messages.

Grammar: a topic (``/`` and name characters, no dot), then dot-separated field names, each
optionally followed by one selector: ``[i]`` (one element), ``[a:b]`` or ``[a:b:c]`` (a slice,
as in Python; ``[a:]`` only where every message has the same length).  A selector on an array of
messages (``/tf.transforms[0].transform.translation.x``) picks one element.  Examples:
``/cmd_vel.angular.z``, ``/scan.ranges[0:360:10]``, ``/joint_states.position[2]``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from .cdr import Node, Selection
from .msgdef import PRIMITIVE_SIZES, STRING, FieldDef

_TOPIC = re.compile(r"^(/[A-Za-z0-9_/~{}]*?)(?:\.(.+))?$")
_SEGMENT = re.compile(r"^([A-Za-z_]\w*)(?:\[(-?\d*)(?::(-?\d*))?(?::(-?\d*))?\])?$")


class PathError(ValueError):
    """A message path that is malformed or names no numeric field; names the path."""


@dataclass(frozen=True)
class MessagePath:
    """A parsed message path: the topic and ``(field, selection or None)`` segments."""

    text: str
    topic: str
    segments: tuple[tuple[str, Selection | None], ...]

    @property
    def fields(self) -> str:
        return self.text[len(self.topic) + 1:]


def _int(text: str | None, path: str) -> int | None:
    if text is None or text == "":
        return None
    value = int(text)
    if value < 0:
        raise PathError(f"message path {path!r}: negative indices are not supported")
    return value


def parse_path(text: str) -> MessagePath:
    """Parse ``/topic.field[...]...``; a one-line :class:`PathError` names what is malformed."""
    if not isinstance(text, str):
        raise PathError(f"a message path must be a string, got {text!r:.60}")
    m = _TOPIC.match(text.strip())
    if m is None or not m.group(2):
        raise PathError(f"message path {text!r}: expected /topic.field (for example "
                        f"/cmd_vel.angular.z)")
    topic, rest = m.group(1).rstrip("/") or "/", m.group(2)
    segments = []
    for part in rest.split("."):
        s = _SEGMENT.match(part)
        if s is None:
            raise PathError(f"message path {text!r}: cannot read {part!r} (a field name with "
                            f"an optional [i] or [a:b:c])")
        name, a, b, c = s.groups()
        if "[" not in part:
            sel = None
        elif b is None and c is None and ":" not in part:
            if a in (None, ""):
                raise PathError(f"message path {text!r}: empty index in {part!r}")
            sel = Selection(index=_int(a, text))
        else:
            step = _int(c, text)
            if step == 0:
                raise PathError(f"message path {text!r}: slice step 0")
            sel = Selection(start=_int(a, text) or 0, stop=_int(b, text), step=step or 1)
            if sel.stop is not None and sel.stop <= sel.start:
                raise PathError(f"message path {text!r}: slice [{a}:{b}] selects no element")
        segments.append((name, sel))
    return MessagePath(text.strip(), topic, tuple(segments))


def add_request(root: Node, path: MessagePath, request: int, defs: dict[str, list[FieldDef]],
                top: str) -> None:
    """Check ``path`` against the topic's definitions and add it to the request tree ``root``.

    Errors name the topic and the field: a field the type lacks, a path that ends on a message
    or a string (not numeric), a selector on a scalar.
    """
    node, mtype = root, top
    for k, (name, sel) in enumerate(path.segments):
        fields = {f.name: f for f in defs.get(mtype, [])}
        where = ".".join(n for n, _ in path.segments[:k + 1])
        if name not in fields:
            raise PathError(f"topic {path.topic} ({top}): no field {where!r} "
                            f"(type {mtype} has: {', '.join(fields) or 'no fields'})")
        f = fields[name]
        last = k == len(path.segments) - 1
        if sel is not None and f.array is None:
            raise PathError(f"topic {path.topic}: field {where!r} is not an array; drop the "
                            f"selector")
        if f.primitive:
            if not last:
                raise PathError(f"topic {path.topic}: field {where!r} is a {f.type}, it has "
                                f"no field {path.segments[k + 1][0]!r}")
            if f.type == STRING or f.type not in PRIMITIVE_SIZES:
                raise PathError(f"topic {path.topic}: field {where!r} is of type {f.type}, "
                                f"not numeric")
            if f.array is not None and sel is None:
                raise PathError(f"topic {path.topic}: field {where!r} is an array of {f.type}: "
                                f"select elements, e.g. {path.text}[0] or {path.text}[0:10]")
            if sel is not None and sel.is_slice and f.array is not None and f.array >= 0 \
                    and sel.stop is None:
                sel = Selection(None, sel.start, f.array, sel.step)
            node.leaves.setdefault(name, []).append((request, sel))
            return
        if last:
            raise PathError(f"topic {path.topic}: field {where!r} is a message ({f.type}), "
                            f"not numeric: name one of its fields")
        if f.array is None:
            node = node.nested.setdefault(name, Node())
        else:
            if sel is None or sel.is_slice:
                raise PathError(f"topic {path.topic}: field {where!r} is an array of messages: "
                                f"pick one element, e.g. {name}[0]")
            node = node.items.setdefault(name, {}).setdefault(sel.index, Node())
        mtype = f.type
