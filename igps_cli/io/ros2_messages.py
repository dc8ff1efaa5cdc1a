"""The ROS 2 side of the log: message definitions, their ``ros2msg`` schema texts, each topic's offered QoS.

What a ROS 2 tool needs to read a log without the message packages installed: the definitions (ROS 2
Humble+ text, fields only) concatenated with their dependencies as rosbag2 stores them, and the QoS profile
each topic is offered with (the channel's metadata, which ``igps_cli.io.bag`` copies into ``metadata.yaml``).
Plain text and no third-party import, so the readers can name the types without loading the writer.
"""

from __future__ import annotations

from functools import lru_cache

__all__ = [
    "JOINT_STATE",
    "LATCHED_TOPICS",
    "POSE_STAMPED",
    "SCHEMAS",
    "STRING",
    "TF_MESSAGE",
    "VECTOR3_STAMPED",
    "offered_qos",
]

_SEPARATOR = "=" * 80

_MSG_TEXT: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/String": "string data\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/Vector3Stamped": "std_msgs/Header header\nVector3 vector\n",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
    ),
}

# Dependencies in the depth-first, first-seen order rosbag2 uses when it concatenates definitions.
_DEPENDENCIES: dict[str, tuple[str, ...]] = {
    "sensor_msgs/JointState": ("std_msgs/Header", "builtin_interfaces/Time"),
    "geometry_msgs/PoseStamped": (
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
    ),
    "geometry_msgs/Vector3Stamped": ("std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Vector3"),
    "tf2_msgs/TFMessage": (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/Transform",
        "geometry_msgs/Vector3",
        "geometry_msgs/Quaternion",
    ),
    "std_msgs/String": (),
}


def _schema_text(short_name: str) -> str:
    """Concatenate a message definition with its dependencies in the rosbag2 ``ros2msg`` form.

    The ``MSG:`` lines use ``pkg/Type`` without ``/msg/``: Foxglove's parser rejects the ``/msg/`` form
    for fields declared as ``std_msgs/Header``, while mcap-ros2 accepts both.
    """
    parts = [_MSG_TEXT[short_name]]
    for dep in _DEPENDENCIES[short_name]:
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{_MSG_TEXT[dep]}")
    return "".join(parts)


#: the message types the recorder writes, by the names the log's schemas and readers use
JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"

#: message type -> its ``ros2msg`` schema text, as the log's Schema records carry it
SCHEMAS: dict[str, bytes] = {
    name: _schema_text(name.replace("/msg/", "/")).encode()
    for name in (JOINT_STATE, POSE_STAMPED, VECTOR3_STAMPED, TF_MESSAGE, STRING)
}

#: Topics published once that a late subscriber must still get: offered transient-local, as
#: robot_state_publisher and tf2's static broadcaster offer them, so ``ros2 bag play`` latches them.
LATCHED_TOPICS = frozenset({"/tf_static", "/robot_description"})


@lru_cache(maxsize=2)
def _qos_text(latched: bool) -> str:
    # rosbag2's YAML-string form with rmw's enums as integers: history 1 = keep last, reliability 1 =
    # reliable, durability 1 = transient local / 2 = volatile, liveliness 1 = automatic; zero durations
    # are rmw's "unspecified" (the defaults).
    zero = "{sec: 0, nsec: 0}"
    return (
        f"- history: 1\n  depth: {1 if latched else 10}\n  reliability: 1\n"
        f"  durability: {1 if latched else 2}\n  deadline: {zero}\n  lifespan: {zero}\n"
        f"  liveliness: 1\n  liveliness_lease_duration: {zero}\n  avoid_ros_namespace_conventions: false\n"
    )


def offered_qos(topic: str) -> str:
    """The QoS profile a topic is offered with, as rosbag2 stores it (channel metadata, metadata.yaml)."""
    return _qos_text(topic in LATCHED_TOPICS)
