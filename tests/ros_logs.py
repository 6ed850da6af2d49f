"""Real ROS 2 MCAP logs for the import tests, written with mcap-ros2-support's own CDR writer.

A small wall world is recorded as a robot would log it: ``/joint_states`` (JointState, the
motor angle and a second joint) at 50 Hz, ``/cmd`` (Float64MultiArray, the command) at 50 Hz,
``/scan`` (LaserScan, the distance reading and two derived beams) at 25 Hz with one stretch
dropped, ``/wall`` (Int32, the hidden wall position) at 10 Hz; episodes are separated by a
silence of one second.
"""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace as M

import numpy as np

from smcbench.ros.standard import DEFINITIONS
from smcbench.worlds import Wall

RATE_HZ = 50
PERIOD_NS = 1_000_000_000 // RATE_HZ
T0_NS = 1_700_000_000 * 1_000_000_000


def stamp(t_ns: int) -> M:
    return M(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def header(t_ns: int, frame: str) -> M:
    return M(stamp=stamp(t_ns), frame_id=frame)


def wall_rollout(n_episodes: int = 6, steps: int = 1500, seed: int = 0):
    """A wall world's episodes (three wall positions, babbling motor) as plain arrays."""
    world = Wall(n_walls=3, p_env=0.003, train_steps=n_episodes * steps, episode_steps=steps,
                 test_steps=steps)
    roll = world.rollout({}, "train", np.random.default_rng(seed))
    return world, roll


def write_robot_log(path: Path, n_episodes: int = 6, steps: int = 1500, seed: int = 0,
                    drop: tuple[int, int] | None = (700, 760), gap_s: float = 1.0,
                    backwards: bool = False, scan_every: int = 2, scan_latency: int = 0,
                    stamp_offset_ns: int = 0) -> dict:
    """Record the rollout as ROS 2 messages; return what was recorded (for the assertions).

    ``drop``: (first, last) step of episode 1 whose ``/scan`` messages are missing;
    ``backwards``: one ``/wall`` message logged earlier than the one before it;
    ``scan_latency``: each ``/scan`` message is logged that many steps after the step it was
    measured at (its header stamp), as a driver with latency would; ``stamp_offset_ns`` is
    added to every ``/scan`` header stamp (another clock).
    """
    from mcap_ros2.writer import Writer

    world, roll = wall_rollout(n_episodes, steps, seed)
    theta = roll.obs["motor"][:, 0]
    command = roll.obs["command"][:, 0]
    reading = roll.obs["sensor"][:, 0]
    wall = roll.truth["wall"]
    episode = roll.obs["episode"]
    gap_ns = int(gap_s * 1e9)
    t = T0_NS + np.arange(len(theta)) * PERIOD_NS + episode * gap_ns
    with open(path, "wb") as f:
        w = Writer(f)
        schemas = {name: w.register_msgdef(name, DEFINITIONS[name]) for name in
                   ("sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray",
                    "sensor_msgs/msg/LaserScan", "std_msgs/msg/Int32")}
        wall_times = []
        for i in range(len(theta)):
            ti = int(t[i])
            w.write_message("/joint_states", schemas["sensor_msgs/msg/JointState"], M(
                header=header(ti, "base"), name=["theta", "other"],
                position=[float(theta[i]), 0.5], velocity=[], effort=[]), log_time=ti,
                publish_time=ti)
            w.write_message("/cmd", schemas["std_msgs/msg/Float64MultiArray"], M(
                layout=M(dim=[M(label="theta", size=1, stride=1)], data_offset=0),
                data=[float(command[i])]), log_time=ti, publish_time=ti)
            dropped = drop is not None and episode[i] == 1 and \
                drop[0] <= roll.obs["t"][i] <= drop[1]
            if i % scan_every == 0 and not dropped:
                lt = ti + scan_latency * PERIOD_NS
                w.write_message("/scan", schemas["sensor_msgs/msg/LaserScan"], M(
                    header=header(ti + stamp_offset_ns, "laser"), angle_min=-0.1, angle_max=0.1,
                    angle_increment=0.1, time_increment=0.0, scan_time=0.04, range_min=0.05,
                    range_max=float(world.s_max),
                    ranges=[float(reading[i]), float(2 * reading[i]), float("inf")],
                    intensities=[]), log_time=lt, publish_time=lt)
            if i % 5 == 0:
                lt = ti
                if backwards and len(wall_times) == 10:
                    lt = wall_times[-1] - 1
                wall_times.append(lt)
                w.write_message("/wall", schemas["std_msgs/msg/Int32"], M(data=int(wall[i])),
                                log_time=lt, publish_time=lt)
        w.finish()
    return {"world": world, "roll": roll, "times": t}


def robot_map(**changes) -> dict:
    """The map of :func:`write_robot_log`'s log (``changes`` replace top-level fields)."""
    m = {
        "name": "test-robot",
        "clock": {"rate_hz": RATE_HZ},
        "motor": ["/joint_states.position[0]"],
        "command": ["/cmd.data[0]"],
        "sensor": ["/scan.ranges[0]"],
        "episodes": {"gap_s": 0.3, "min_steps": 100},
        "split": {"test_fraction": 0.34},
        "truth": {"name": "wall", "paths": ["/wall.data"]},
        "prediction": {"outcome_bins": 12, "context_bins": 8, "horizons": [1, 5], "window": 40},
    }
    m.update(changes)
    return m


def write_robot_bag(path: Path, kind: str, n_episodes: int = 4, steps: int = 600,
                    seed: int = 0) -> dict:
    """The same recording as :func:`write_robot_log` (no dropped stretch) as a ROS 1 bag
    (``kind="ros1"``) or a ROS 2 sqlite3 bag folder (``"rosbag2"``), written by rosbags."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    T = store.types
    world, roll = wall_rollout(n_episodes, steps, seed)
    episode = roll.obs["episode"]
    t = T0_NS + np.arange(len(episode)) * PERIOD_NS + episode * 1_000_000_000

    def head(ti: int, frame: str):
        stamp = T["builtin_interfaces/msg/Time"](sec=int(ti // 10**9), nanosec=int(ti % 10**9))
        extra = {"seq": 0} if kind == "ros1" else {}
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    def serialize(msg, name: str):
        return store.serialize_ros1(msg, name) if kind == "ros1" else store.serialize_cdr(msg, name)
    names = ("sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray",
             "sensor_msgs/msg/LaserScan", "std_msgs/msg/Int32")
    if kind == "ros1":
        from rosbags.rosbag1 import Writer
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer
        writer = Writer(path, version=9)
    with writer as w:
        conns = {topic: w.add_connection(topic, name, typestore=store) for topic, name in
                 zip(("/joint_states", "/cmd", "/scan", "/wall"), names)}
        for i in range(len(episode)):
            ti = int(t[i])
            msgs = {
                "/joint_states": T[names[0]](header=head(ti, "base"), name=["theta", "other"],
                                             position=np.array([roll.obs["motor"][i, 0], 0.5]),
                                             velocity=np.zeros(0), effort=np.zeros(0)),
                "/cmd": T[names[1]](layout=T["std_msgs/msg/MultiArrayLayout"](
                    dim=[T["std_msgs/msg/MultiArrayDimension"](label="theta", size=1, stride=1)],
                    data_offset=0), data=np.array([roll.obs["command"][i, 0]])),
                "/scan": T[names[2]](header=head(ti, "laser"), angle_min=-0.1, angle_max=0.1,
                                     angle_increment=0.1, time_increment=0.0, scan_time=0.04,
                                     range_min=0.05, range_max=float(world.s_max),
                                     ranges=np.array([roll.obs["sensor"][i, 0], 1.0, np.inf],
                                                     np.float32),
                                     intensities=np.zeros(0, np.float32)),
            }
            if i % 5 == 0:
                msgs["/wall"] = T[names[3]](data=int(roll.truth["wall"][i]))
            for topic, msg in msgs.items():
                w.write(conns[topic], ti, serialize(msg, msg.__msgtype__))
    return {"world": world, "roll": roll, "times": t}
