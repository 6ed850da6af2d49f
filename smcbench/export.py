"""Export a log as per-step JSON messages with JSON schemas, for viewing and plotting in Foxglove.

This is for looking at data, not for computing on it: per-step messages are two orders of
magnitude slower to write and read than the columnar batches of the dataset logs.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from .files import atomic_file
from .logs import PERIOD_NS, LogReader
from .logs.writer import library_string

_JSON_TYPES = {"f": "number", "i": "integer", "u": "integer"}


def _schema(title: str, table: dict[str, np.ndarray]) -> bytes:
    props = {}
    for name, arr in table.items():
        kind = _JSON_TYPES[arr.dtype.kind]
        props[name] = ({"type": kind} if arr.ndim == 1 else
                       {"type": "array", "items": {"type": kind}})
    return json.dumps({"title": title, "type": "object", "properties": props},
                      sort_keys=True).encode()


def export_foxglove(src: Path, dst: Path, max_steps: int | None = None) -> int:
    """Write observations (``/obs``) and per-step truth (``/truth``) of ``src`` step by step."""
    reader = LogReader(src)
    tables = {"/obs": reader.table("/obs")}
    if "/truth" in reader.topics:
        tables["/truth"] = reader.table("/truth")
    n = len(tables["/obs"]["t"]) if max_steps is None else min(max_steps, len(tables["/obs"]["t"]))
    count = 0
    with atomic_file(dst) as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library=library_string())
        for topic, table in tables.items():
            sid = w.register_schema(f"smcbench{topic.replace('/', '.')}", "jsonschema",
                                    _schema(topic, table))
            cid = w.register_channel(topic, "json", sid)
            rows = {k: v[:n].tolist() for k, v in table.items()}
            keys = list(rows)
            for i in range(n):  # per-step messages are the point of this export
                msg = json.dumps({k: rows[k][i] for k in keys}, separators=(",", ":")).encode()
                w.add_message(cid, log_time=i * PERIOD_NS, publish_time=i * PERIOD_NS,
                              data=msg, sequence=i)
                count += 1
        w.add_metadata("smcbench", {"source": src.name, "spec": reader.metadata.get("spec", "")})
        w.finish()
    return count


#: step rate and the silence between episodes of a ROS 2 export (log time; no wall clock)
ROS2_RATE_HZ = 100
ROS2_GAP_S = 1.0
#: log time of the first step (2001-09-09, a fixed instant: the bytes never depend on now)
ROS2_T0_NS = 1_000_000_000 * 1_000_000_000


def _ros2_topics(obs: dict[str, np.ndarray], truth: dict[str, np.ndarray], description: dict,
                 stamp: np.ndarray) -> list[tuple[str, str, np.ndarray]]:
    """(topic, message type, serialized messages (n, bytes)) of one split, by the body's form:
    the motor state as ``sensor_msgs/msg/JointState``, the command as
    ``std_msgs/msg/Float64MultiArray``, a scalar sensor as ``sensor_msgs/msg/Range``, a square
    ``uint8`` sensor (the retina's camera) as a ``mono8`` ``sensor_msgs/msg/Image``, any other
    as ``Float64MultiArray``, and each per-step truth label as ``std_msgs/msg/Int32``."""
    from .ros.encode import FixedLayout
    n = len(stamp)
    motor = np.asarray(obs["motor"], np.float64).reshape(n, -1)
    command = np.asarray(obs["command"], np.float64).reshape(n, -1)
    sensor = np.asarray(obs["sensor"]).reshape(n, -1)
    out = []
    if motor.shape[1]:
        names = [str(x) for x in description.get("motor_names") or []]
        names = names if len(names) == motor.shape[1] else [f"motor_{k}" for k in range(motor.shape[1])]
        msg = (FixedLayout(n).header(stamp, "body").strings(names).sequence(motor, "<f8")
               .sequence(np.zeros((n, 0)), "<f8").sequence(np.zeros((n, 0)), "<f8"))
        out.append(("/joint_states", "sensor_msgs/msg/JointState", msg.messages()))

    def multiarray(values: np.ndarray) -> np.ndarray:
        return (FixedLayout(n).scalar(0, "<u4").scalar(0, "<u4")       # layout: no dims, offset 0
                .sequence(values, "<f8").messages())
    out.append(("/motor_command", "std_msgs/msg/Float64MultiArray", multiarray(command)))
    side = int(round(np.sqrt(sensor.shape[1])))
    if sensor.shape[1] == 1:
        s = sensor[:, 0].astype(np.float64)
        msg = (FixedLayout(n).header(stamp, "sensor").scalar(1, "u1").scalar(0.0, "<f4")
               .scalar(float(s.min()) if n else 0.0, "<f4").scalar(float(s.max()) if n else 0.0, "<f4")
               .scalar(s, "<f4"))
        out.append(("/range", "sensor_msgs/msg/Range", msg.messages()))
    elif sensor.dtype == np.uint8 and side * side == sensor.shape[1]:
        msg = (FixedLayout(n).header(stamp, "camera").scalar(side, "<u4").scalar(side, "<u4")
               .string("mono8").scalar(0, "u1").scalar(side, "<u4").sequence(sensor, "u1"))
        out.append(("/camera/image", "sensor_msgs/msg/Image", msg.messages()))
    else:
        out.append(("/sensor", "std_msgs/msg/Float64MultiArray", multiarray(sensor.astype(np.float64))))
    for name, values in sorted(truth.items()):
        v = np.asarray(values)
        if v.ndim == 1 and v.dtype.kind in "iu":
            out.append((f"/truth/{name}", "std_msgs/msg/Int32",
                        FixedLayout(n).scalar(v, "<i4").messages()))
    return out


def export_ros2(folder: Path, dst: Path, max_steps: int | None = None) -> int:
    """Write an instance's train then test episodes (observations and per-step truth) as a ROS 2
    MCAP of standard message types (CDR), readable by Foxglove and ROS 2 bag readers; return
    the number of messages.

    Steps are :data:`ROS2_RATE_HZ` apart, each episode starts :data:`ROS2_GAP_S` after the last
    one ended (``smcbench import`` with ``episodes.gap_s`` below it splits them again), and a
    metadata record ``smcbench`` carries the source spec.  ``max_steps`` exports only the first
    steps of each split.  The bytes depend on the instance alone.
    """
    from .ros.standard import DEFINITIONS
    folder = Path(folder)
    period = 1_000_000_000 // ROS2_RATE_HZ
    gap = int(ROS2_GAP_S * 1_000_000_000)
    splits, t_next = [], ROS2_T0_NS
    spec = ""
    for split in ("train", "test"):
        reader = LogReader(folder / f"{split}.mcap")
        spec = reader.metadata.get("spec", spec)
        description = json.loads(reader.metadata.get("description", "{}") or "{}")
        obs = reader.table("/obs")
        truth = reader.table("/truth") if "/truth" in reader.topics else {}
        n = len(obs["t"]) if max_steps is None else min(max_steps, len(obs["t"]))
        obs = {k: v[:n] for k, v in obs.items()}
        truth = {k: v[:n] for k, v in truth.items()}
        ep = np.asarray(obs["episode"])
        first = np.r_[True, ep[1:] != ep[:-1]] if n else np.zeros(0, bool)
        stamp = t_next + np.arange(n, dtype=np.int64) * period + (np.cumsum(first) - 1) * gap
        t_next = int(stamp[-1]) + period + gap if n else t_next
        splits.append(_ros2_topics(obs, truth, description, stamp) + [("", "", stamp)])
    count = 0
    with atomic_file(dst) as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library=library_string())
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topics in splits:
            *messages, (_, _, stamp) = topics
            for topic, mtype, _ in messages:
                if mtype not in schemas:
                    schemas[mtype] = w.register_schema(mtype, "ros2msg", DEFINITIONS[mtype].encode())
                if topic not in channels:
                    channels[topic] = w.register_channel(topic, "cdr", schemas[mtype])
            rows = [(channels[topic], data) for topic, _, data in messages]
            for i, t in enumerate(stamp.tolist()):   # per-step messages are the point of it
                for cid, data in rows:
                    w.add_message(cid, log_time=t, publish_time=t, data=data[i].tobytes(),
                                  sequence=count)
                    count += 1
        w.add_metadata("smcbench", {"source": folder.name, "spec": spec})
        w.finish()
    return count
