"""The topic contract of ARCHITECTURE.md as data: each topic, its ROS type and
the record class it carries. One topic carries one type.

Custom `sunsync_msgs` types are `.msg` files in `sunsync.datasets.msgs`;
`custom_msg_types()` parses them and `make_typestore()` gives a rosbags
typestore of ROS 2 Jazzy plus those types.
"""

from __future__ import annotations

from importlib import resources
from typing import TYPE_CHECKING, Final, NamedTuple

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from sunsync.datasets import records as rec
from sunsync.datasets.errors import BagFormatError

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict
    from rosbags.typesys.store import Typestore

CUSTOM_PACKAGE: Final = "sunsync_msgs"


class TopicSpec(NamedTuple):
    """A contract row: the ROS 2 message type name and the record class."""

    ros_type: str
    record_type: type


TOPICS: Final[dict[str, TopicSpec]] = {
    "/clock": TopicSpec("rosgraph_msgs/msg/Clock", rec.Clock),
    "/tf": TopicSpec("tf2_msgs/msg/TFMessage", rec.TfMessage),
    "/tf_static": TopicSpec("tf2_msgs/msg/TFMessage", rec.TfMessage),
    "/stereo/left/image_raw": TopicSpec("sensor_msgs/msg/Image", rec.Image),
    "/stereo/right/image_raw": TopicSpec("sensor_msgs/msg/Image", rec.Image),
    "/stereo/left/image_raw/compressed": TopicSpec(
        "sensor_msgs/msg/CompressedImage", rec.CompressedImage
    ),
    "/stereo/right/image_raw/compressed": TopicSpec(
        "sensor_msgs/msg/CompressedImage", rec.CompressedImage
    ),
    "/stereo/left/camera_info": TopicSpec("sensor_msgs/msg/CameraInfo", rec.CameraInfo),
    "/stereo/right/camera_info": TopicSpec("sensor_msgs/msg/CameraInfo", rec.CameraInfo),
    "/scan": TopicSpec("sensor_msgs/msg/LaserScan", rec.LaserScan),
    "/gnss/fix": TopicSpec("sensor_msgs/msg/NavSatFix", rec.GnssFix),
    "/gnss/heading": TopicSpec("sensor_msgs/msg/Imu", rec.GnssHeading),
    "/tilt": TopicSpec("sensor_msgs/msg/Imu", rec.Tilt),
    "/imu/data": TopicSpec("sensor_msgs/msg/Imu", rec.ImuSample),
    "/joint_states": TopicSpec("sensor_msgs/msg/JointState", rec.JointStates),
    "/wheel_odom": TopicSpec("nav_msgs/msg/Odometry", rec.Odometry),
    "/cmd_arc": TopicSpec("geometry_msgs/msg/TwistStamped", rec.CmdArc),
    "/power/bus_a": TopicSpec("sensor_msgs/msg/BatteryState", rec.BatteryState),
    "/power/bus_b": TopicSpec("sensor_msgs/msg/BatteryState", rec.BatteryState),
    "/power/telemetry": TopicSpec("sunsync_msgs/msg/PowerTelemetry", rec.PowerTelemetry),
    "/hardware/status": TopicSpec("sunsync_msgs/msg/HardwareStatus", rec.HardwareStatus),
    "/localization/odometry": TopicSpec("nav_msgs/msg/Odometry", rec.Odometry),
    "/traversability": TopicSpec("nav_msgs/msg/OccupancyGrid", rec.OccupancyGrid),
    "/traversability/certainty": TopicSpec("nav_msgs/msg/OccupancyGrid", rec.OccupancyGrid),
    "/plan": TopicSpec("nav_msgs/msg/Path", rec.Path),
    "/plan/waypoints": TopicSpec("sunsync_msgs/msg/PlanWaypoints", rec.PlanWaypoints),
    "/executive/status": TopicSpec("sunsync_msgs/msg/ExecutiveStatus", rec.ExecutiveStatus),
    "/bumper": TopicSpec("sunsync_msgs/msg/BumperEvent", rec.BumperEvent),
    "/operator/command": TopicSpec("sunsync_msgs/msg/OperatorCommand", rec.OperatorCommand),
    "/autonomy/mode": TopicSpec("std_msgs/msg/String", rec.AutonomyModeState),
    "/diagnostics": TopicSpec("diagnostic_msgs/msg/DiagnosticArray", rec.Diagnostics),
    "/link": TopicSpec("std_msgs/msg/Bool", rec.LinkState),
    "/ground_truth/odometry": TopicSpec("nav_msgs/msg/Odometry", rec.Odometry),
    "/ground_truth/depth": TopicSpec("sensor_msgs/msg/Image", rec.Image),
    "/ground_truth/rocks": TopicSpec("visualization_msgs/msg/MarkerArray", rec.RockList),
    "/ground_truth/collisions": TopicSpec("sunsync_msgs/msg/Contact", rec.Contact),
}


def topic_spec(topic: str) -> TopicSpec:
    """The contract row of `topic`; BagFormatError naming it when it has none."""
    try:
        return TOPICS[topic]
    except KeyError:
        msg = (
            f"topic {topic!r} is not in the topic contract; use one of the topics in "
            "sunsync.datasets.bags.contract.TOPICS (ARCHITECTURE.md, 'The topic contract') "
            "or add it there first"
        )
        raise BagFormatError(msg) from None


def custom_msg_types() -> Typesdict:
    """The `sunsync_msgs` types parsed from the packaged `.msg` files."""
    typs: Typesdict = {}
    folder = resources.files("sunsync.datasets.msgs")
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".msg"):
            name = f"{CUSTOM_PACKAGE}/msg/{entry.name[: -len('.msg')]}"
            typs.update(get_types_from_msg(entry.read_text(encoding="utf-8"), name))
    if not typs:
        msg = (
            "no sunsync_msgs .msg files found in package sunsync.datasets.msgs; "
            "reinstall sunsync (the .msg files are package data)"
        )
        raise BagFormatError(msg)
    return typs


def make_typestore() -> Typestore:
    """A fresh rosbags typestore: ROS 2 Jazzy's standard types plus `sunsync_msgs`."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    typestore.register(custom_msg_types())
    return typestore
