"""Importing a recorded ROS 2 log against decoding it with the ROS 2 decoder alone.

A ROS 2 MCAP of N messages (default 1e6) is written: ``/joint_states`` (JointState, two joints),
``/motor_command`` (Float64MultiArray) and ``/scan`` (LaserScan, 36 ranges) at 100 Hz each, in
episodes of 20 s.  Then, each timed on one thread (CPU time beside wall time):

* **decoder**: mcap-ros2-support's decoder on every message's bytes, already in memory (the
  reference a whole-message decoder needs, reading excluded);
* **read**: the mcap reader's pass over the messages (raw bytes, no decoding);
* **import**: ``smcbench.import_log`` of the file, everything included (read, vectorised
  decode, step clock, episodes, queries, both splits written with manifest and hashes).

The ratio import / decoder is the figure the issue asks for (at most 3).

    python benchmarks/bench_import.py [--messages 1000000]
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

RATE_HZ = 100
EPISODE_S = 20


def write_log(path: Path, n_messages: int) -> None:
    """Three topics of n/3 messages each, serialized by the export's fixed-layout encoder."""
    from mcap.writer import CompressionType, Writer

    from smcbench.ros.encode import FixedLayout
    from smcbench.ros.standard import DEFINITIONS
    n = n_messages // 3
    rng = np.random.default_rng(0)
    step = np.arange(n, dtype=np.int64)
    stamp = 10**18 + step * (10**9 // RATE_HZ) + (step // (EPISODE_S * RATE_HZ)) * 10**9
    theta = np.cumsum(rng.normal(0, 0.05, n))
    joints = np.column_stack([theta, np.sin(theta)])
    topics = [
        ("/joint_states", "sensor_msgs/msg/JointState",
         FixedLayout(n).header(stamp, "base").strings(["a", "b"]).sequence(joints, "<f8")
         .sequence(np.zeros((n, 0)), "<f8").sequence(np.zeros((n, 0)), "<f8").messages()),
        ("/motor_command", "std_msgs/msg/Float64MultiArray",
         FixedLayout(n).scalar(0, "<u4").scalar(0, "<u4")
         .sequence(np.diff(theta, prepend=0.0)[:, None], "<f8").messages()),
        ("/scan", "sensor_msgs/msg/LaserScan",
         FixedLayout(n).header(stamp, "laser").scalar(-1.0, "<f4").scalar(1.0, "<f4")
         .scalar(0.05, "<f4").scalar(0.0, "<f4").scalar(0.01, "<f4").scalar(0.1, "<f4")
         .scalar(10.0, "<f4").sequence(2 + np.cos(theta[:, None] + np.linspace(-1, 1, 36)), "<f4")
         .sequence(np.zeros((n, 0)), "<f4").messages()),
    ]
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="bench")
        cids = []
        for topic, mtype, _ in topics:
            sid = w.register_schema(mtype, "ros2msg", DEFINITIONS[mtype].encode())
            cids.append(w.register_channel(topic, "cdr", sid))
        for i, t in enumerate(stamp.tolist()):
            for cid, (_, _, data) in zip(cids, topics):
                w.add_message(cid, log_time=t, publish_time=t, data=data[i].tobytes())
        w.finish()


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--messages", type=int, default=1_000_000)
    args = p.parse_args()
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from smcbench.ros import import_log
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "robot.mcap"
        _, w_write, _ = timed(lambda: write_log(log, args.messages))

        def read():
            with open(log, "rb") as f:
                reader = make_reader(f)
                return [(s, c, m.data) for s, c, m in reader.iter_messages(log_time_order=False)]
        raw, w_read, c_read = timed(read)
        factory = DecoderFactory()
        decoders = {}

        def decode(messages):
            for schema, channel, data in messages:
                dec = decoders.get(schema.id)
                if dec is None:
                    dec = decoders[schema.id] = factory.decoder_for("cdr", schema)
                dec(data)
        _, w_dec, c_dec = timed(lambda: decode(raw))
        raw.clear()
        mp = Path(tmp) / "map.json"
        mp.write_text(json.dumps({
            "name": "bench", "clock": {"rate_hz": RATE_HZ},
            "motor": ["/joint_states.position[0:2]"], "command": ["/motor_command.data[0]"],
            "sensor": ["/scan.ranges[0:36:4]"], "episodes": {"gap_s": 0.5, "min_steps": 100},
            "split": {"test_fraction": 0.25}, "n_contingencies": 4}))
        _, w_imp, c_imp = timed(lambda: import_log(log, mp, Path(tmp) / "out"))
    n = 3 * (args.messages // 3)
    print(f"{n} messages (written in {w_write:.1f} s)")
    print(f"  ROS 2 decoder alone : {w_dec:7.2f} s wall {c_dec:7.2f} s CPU ({1e6 * w_dec / n:.1f} us/msg)")
    print(f"  mcap raw read       : {w_read:7.2f} s wall {c_read:7.2f} s CPU")
    print(f"  smcbench import     : {w_imp:7.2f} s wall {c_imp:7.2f} s CPU")
    print(f"  ratio import / decoder: {w_imp / w_dec:.2f} (wall), {c_imp / c_dec:.2f} (CPU)")


if __name__ == "__main__":
    main()
