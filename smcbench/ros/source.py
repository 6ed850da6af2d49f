"""Read the raw messages of chosen topics from a recorded log: ROS 2 MCAP, ROS 1 bag, ROS 2 bag.

A ROS 2 MCAP is read with the ``mcap`` library (a core dependency); ROS 1 bags (``.bag``) and
ROS 2 bag folders (``metadata.yaml`` with sqlite3 or MCAP storage) with ``rosbags``, the
optional extra ``ros``.  Nothing is decoded here: each topic comes back as its message type,
its definition text, its wire format and its messages' bytes and log times, in the order the
log holds them (so that a clock going backwards is seen, not sorted away).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cdr import Payloads
from .mcapraw import read_channels

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0"
ROS_EXTRA_MISSING = "reading {what} needs rosbags: pip install 'smcbench[ros]'"


class SourceError(ValueError):
    """A log that cannot be read as a recorded ROS log, or lacks a topic; names the file."""


@dataclass
class TopicData:
    """The messages of one topic: ``times`` (log time, ns) and ``payloads`` in log order."""

    topic: str
    type: str
    definition: str
    flavor: str
    times: np.ndarray
    payloads: Payloads


def log_kind(path: Path) -> str:
    """``mcap``, ``ros1`` or ``rosbag2`` (a bag folder), from the file's first bytes."""
    path = Path(path)
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag2"
        raise SourceError(f"{path}: a folder without metadata.yaml is no ROS 2 bag")
    if not path.is_file():
        raise SourceError(f"{path}: no such log")
    with open(path, "rb") as f:
        head = f.read(16)
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(b"SQLite format 3"):
        raise SourceError(f"{path}: a ROS 2 sqlite3 bag is read from its folder (the one "
                          f"holding metadata.yaml), not from the .db3 file")
    raise SourceError(f"{path}: neither MCAP, a ROS 1 bag nor a ROS 2 bag folder")


def read_topics(path: Path, topics: set[str]) -> dict[str, TopicData]:
    """The raw messages of ``topics`` (all must be in the log) from any supported log."""
    kind = log_kind(Path(path))
    if kind == "mcap":
        return _read_mcap(Path(path), topics)
    return _read_rosbags(Path(path), topics, kind)


def _missing(path: Path, topics: set[str], present: dict[str, str]) -> None:
    lacking = sorted(topics - set(present))
    if lacking:
        have = ", ".join(sorted(present)) or "none"
        raise SourceError(f"{path}: the map names topic {lacking[0]}, which the log does not "
                          f"have (its topics: {have[:300]})")


def _read_mcap(path: Path, topics: set[str]) -> dict[str, TopicData]:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
        except (McapError, ValueError, EOFError) as exc:
            raise SourceError(f"{path}: not a readable MCAP file ({exc})") from None
        if summary is None:
            raise SourceError(f"{path}: the MCAP file has no summary (an unfinished recording? "
                              f"`mcap recover` it first)")
        present = {ch.topic: ch for ch in summary.channels.values()}
        _missing(path, topics, {t: "" for t in present})
        info = {}
        for topic in sorted(topics):
            ch = present[topic]
            schema = summary.schemas.get(ch.schema_id)
            if ch.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
                raise SourceError(f"{path}: topic {topic} is not a ROS 2 topic (message "
                                  f"encoding {ch.message_encoding!r}, schema encoding "
                                  f"{getattr(schema, 'encoding', None)!r}; expected cdr/ros2msg)")
            info[topic] = (schema.name, schema.data.decode())
        try:
            fast = read_channels(f, summary, {present[t].id: t for t in sorted(topics)})
        except (ValueError, EOFError, IndexError, struct.error) as exc:
            raise SourceError(f"{path}: cannot read the messages ({exc})") from None
        if fast is not None:
            return {t: TopicData(t, info[t][0], info[t][1], "cdr", fast[t][0],
                                 Payloads(fast[t][1], fast[t][2])) for t in sorted(topics)}
        chunks: dict[str, list[bytes]] = {t: [] for t in topics}
        times: dict[str, list[int]] = {t: [] for t in topics}
        try:
            # not fully indexed: the mcap library's reader, record by record
            # log order (not log-time order): a clock that goes backwards must be seen
            for _, channel, message in reader.iter_messages(topics=sorted(topics),
                                                            log_time_order=False):
                chunks[channel.topic].append(message.data)
                times[channel.topic].append(message.log_time)
        except (McapError, ValueError, EOFError) as exc:
            raise SourceError(f"{path}: cannot read the messages ({exc})") from None
    return {t: TopicData(t, info[t][0], info[t][1], "cdr", np.asarray(times[t], np.int64),
                         Payloads.join(chunks[t])) for t in sorted(topics)}


def _read_rosbags(path: Path, topics: set[str], kind: str) -> dict[str, TopicData]:
    try:
        from rosbags.rosbag1 import Reader as Reader1
        from rosbags.rosbag2 import Reader as Reader2
    except ImportError:
        raise SourceError(ROS_EXTRA_MISSING.format(
            what="a ROS 1 bag" if kind == "ros1" else "a ROS 2 bag folder")) from None
    reader_cls = Reader1 if kind == "ros1" else Reader2
    try:
        with reader_cls(path) as reader:
            present = {c.topic: c for c in reader.connections}
            _missing(path, topics, {t: "" for t in present})
            conns = [c for c in reader.connections if c.topic in topics]
            info = {c.topic: (c.msgtype, _definition(c, kind)) for c in conns}
            chunks: dict[str, list[bytes]] = {t: [] for t in topics}
            times: dict[str, list[int]] = {t: [] for t in topics}
            for conn, timestamp, raw in reader.messages(connections=conns):
                chunks[conn.topic].append(bytes(raw))
                times[conn.topic].append(timestamp)
    except SourceError:
        raise
    except Exception as exc:  # rosbags raises its own reader errors per format
        raise SourceError(f"{path}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    flavor = "ros1" if kind == "ros1" else "cdr"
    return {t: TopicData(t, info[t][0], info[t][1], flavor, np.asarray(times[t], np.int64),
                         Payloads.join(chunks[t])) for t in sorted(topics)}


def _definition(conn, kind: str) -> str:
    """A connection's ``.msg`` definition text: the bag's own, else (a bag that stores none,
    or only IDL) the standard types' of ROS 1 Noetic or ROS 2 Humble."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_typestore
    msgdef = conn.msgdef
    if msgdef.format == MessageDefinitionFormat.MSG and msgdef.data.strip():
        return msgdef.data
    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    if conn.msgtype not in store.types:
        raise SourceError(f"topic {conn.topic}: the bag stores no .msg definition of "
                          f"{conn.msgtype} and it is no standard ROS type")
    return store.generate_msgdef(conn.msgtype, ros_version=1 if kind == "ros1" else 2)[0]
