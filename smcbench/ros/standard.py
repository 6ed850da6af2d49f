"""The ROS 2 definitions of the standard message types smcbench writes (``export --ros2``) and
its tests record, as the concatenated ``ros2msg`` text an MCAP schema carries (comments left
out; the field lists are those of ROS 2's ``std_msgs``, ``sensor_msgs`` and ``geometry_msgs``).
"""
from __future__ import annotations

_HEADER = """builtin_interfaces/Time stamp
string frame_id"""
_TIME = """int32 sec
uint32 nanosec"""
_VECTOR3 = """float64 x
float64 y
float64 z"""
_LAYOUT = """MultiArrayDimension[] dim
uint32 data_offset"""
_DIMENSION = """string label
uint32 size
uint32 stride"""


def _concat(top: str, *nested: tuple[str, str]) -> str:
    parts = [top] + [f"{'=' * 80}\nMSG: {name}\n{text}" for name, text in nested]
    return "\n".join(parts)


_H = (("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME))

#: type name -> concatenated definition
DEFINITIONS = {
    "std_msgs/msg/Header": _concat(_HEADER, ("builtin_interfaces/Time", _TIME)),
    "std_msgs/msg/Int32": "int32 data",
    "std_msgs/msg/Float64": "float64 data",
    "std_msgs/msg/Float64MultiArray": _concat(
        "MultiArrayLayout layout\nfloat64[] data", ("std_msgs/MultiArrayLayout", _LAYOUT),
        ("std_msgs/MultiArrayDimension", _DIMENSION)),
    "geometry_msgs/msg/Twist": _concat("Vector3 linear\nVector3 angular",
                                       ("geometry_msgs/Vector3", _VECTOR3)),
    "sensor_msgs/msg/JointState": _concat(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort", *_H),
    "sensor_msgs/msg/Range": _concat(
        "uint8 ULTRASOUND=0\nuint8 INFRARED=1\nstd_msgs/Header header\nuint8 radiation_type\n"
        "float32 field_of_view\nfloat32 min_range\nfloat32 max_range\nfloat32 range", *_H),
    "sensor_msgs/msg/LaserScan": _concat(
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities", *_H),
    "sensor_msgs/msg/Image": _concat(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data", *_H),
}
