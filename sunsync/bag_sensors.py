"""A recorded bag's sensor streams, as a topic map names them, gathered into the
fusion's `SensorSet`.

Each mapped topic is checked against the bag (present, of the sensor's ROS
type, with messages) and its messages are read into the sensor's record type
whatever the topic is called, from ROS 1 or ROS 2 bags alike. A sensor's pose
in the base frame is the map's `T_base_sensor`; when that is absent it is
looked up in the bag's /tf_static (composing the static tree), and a sensor
whose frame is the base frame itself sits at the origin. GNSS fixes are fused
in ENU at the map's `enu_origin` when it gives one (else at the first fix).
NavSatFix messages without a fix (status -1, or a non-finite position) carry no
position (sensor_msgs/NavSatStatus) and are left out.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from sunsync.datasets.bags.convert import from_ros
from sunsync.datasets.bags.io import open_reader, read_messages
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import BagFormatError, TopicMapError
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import (
    GnssFix,
    GnssHeading,
    ImuSample,
    Odometry,
    TfMessage,
    Tilt,
)
from sunsync.localization.alignment import matrix_to_quat, quat_to_matrix
from sunsync.localization.sensor_set import Extrinsic, SensorSet
from sunsync.topic_map import SENSOR_ROS_TYPES, TopicMap

_RECORD_TYPES: Final[dict[str, type]] = {
    "imu": ImuSample,
    "odometry": Odometry,
    "gnss": GnssFix,
    "heading": GnssHeading,
    "tilt": Tilt,
}
_TF_STATIC: Final = "/tf_static"
_TF_TYPE: Final = "tf2_msgs/msg/TFMessage"
_NO_FIX: Final = -1  # sensor_msgs/NavSatStatus.STATUS_NO_FIX


@dataclass(frozen=True)
class BagSensors:
    """What one bag gives the fusion."""

    sensors: SensorSet
    counts: Mapping[str, int]  # messages read per mapped sensor (GNSS: fixes kept)


def _check_topics(path: Path, topic_map: TopicMap, types: Mapping[str, str]) -> None:
    """Every mapped topic is in the bag; sensor topics carry their sensor's type (the
    ground truth's pose types are checked where it is read)."""
    wanted: list[tuple[str, str, str | None]] = [
        (f"sensors.{n}", s.topic, SENSOR_ROS_TYPES[n]) for n, s in topic_map.sensors.items()
    ]
    if topic_map.ground_truth is not None:
        wanted.append(("ground_truth", topic_map.ground_truth.topic, None))
    for field, topic, ros_type in wanted:
        if topic not in types:
            listed = ", ".join(sorted(types)) or "none"
            msg = (
                f"bag {path} has no topic {topic} ({field}.topic in {topic_map.source}); "
                f"its topics: {listed}. Map a topic it has, or drop [{field}]"
            )
            raise TopicMapError(msg)
        if ros_type is not None and types[topic] != ros_type:
            msg = (
                f"topic {topic} in bag {path} is {types[topic]}, but {field} reads "
                f"{ros_type}; map a {ros_type} topic in {topic_map.source}"
            )
            raise TopicMapError(msg)


def _frame(name: str) -> str:
    return name.strip("/")


def _matrix(xyz: tuple[float, ...], quat_wxyz: tuple[float, ...]) -> NDArray[np.float64]:
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(np.asarray([quat_wxyz], dtype=np.float64))[0]
    t[:3, 3] = xyz
    return t


def _root_chain(
    frame: str, parents: Mapping[str, tuple[str, NDArray[np.float64]]]
) -> dict[str, NDArray[np.float64]]:
    """T_ancestor_frame for `frame` and each of its ancestors in the static tree."""
    chain = {frame: np.eye(4)}
    t = np.eye(4)
    while frame in parents and len(chain) <= len(parents):
        frame, t_parent_child = parents[frame][0], parents[frame][1]
        t = t_parent_child @ t
        chain[frame] = t
    return chain


def static_extrinsic(
    base_frame: str, sensor_frame: str, static: list[TfMessage]
) -> Extrinsic | None:
    """T_base_sensor through the /tf_static tree; None when the two frames are
    not connected by it."""
    parents: dict[str, tuple[str, NDArray[np.float64]]] = {}
    for msg in static:
        for tf in msg.transforms:
            parents[_frame(tf.child_frame_id)] = (
                _frame(tf.parent_frame_id),
                _matrix(tf.translation_m, tf.quat_wxyz),
            )
    from_sensor = _root_chain(sensor_frame, parents)
    from_base = _root_chain(base_frame, parents)
    common = next((f for f in from_sensor if f in from_base), None)
    if common is None:
        return None
    t = np.linalg.inv(from_base[common]) @ from_sensor[common]
    quat = matrix_to_quat(t[None, :3, :3])[0]
    return Extrinsic(
        (float(t[0, 3]), float(t[1, 3]), float(t[2, 3])),
        (float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
    )


def _sensor_frame(name: str, record: Any) -> str:
    # Odometry twist is in its child frame (nav_msgs/Odometry); other sensors in frame_id.
    return _frame(record.child_frame_id if name == "odometry" else record.frame_id)


def _extrinsics(
    path: Path, topic_map: TopicMap, streams: Mapping[str, list[Any]], static: list[TfMessage]
) -> dict[str, Extrinsic]:
    out: dict[str, Extrinsic] = {}
    for name, sensor in topic_map.sensors.items():
        if sensor.T_base_sensor is not None:
            out[name] = sensor.T_base_sensor
            continue
        frame = _sensor_frame(name, streams[name][0])
        if frame in ("", topic_map.base_frame):
            continue  # the sensor's data is already in the base frame
        found = static_extrinsic(topic_map.base_frame, frame, static)
        if found is None:
            msg = (
                f"sensors.{name} ({sensor.topic}) in bag {path} is in frame {frame!r}, and the "
                f"bag's /tf_static does not connect it to base_frame {topic_map.base_frame!r}; "
                f"add T_base_sensor = {{ xyz_m = [x, y, z], rpy_rad = [r, p, y] }} to "
                f"[sensors.{name}] in {topic_map.source}, or set base_frame"
            )
            raise TopicMapError(msg)
        out[name] = found
    return out


def _has_fix(fix: GnssFix) -> bool:
    position = (fix.latitude_deg, fix.longitude_deg, fix.altitude_m)
    return fix.status != _NO_FIX and bool(np.all(np.isfinite(position)))


def read_bag_sensors(bag: str | os.PathLike[str], topic_map: TopicMap) -> BagSensors:
    """The mapped streams of `bag` as a SensorSet (the ground-truth topic, when
    mapped, is only checked to be there: metrics read it).

    Raises BagFormatError for a bag that cannot be opened or read to its end,
    TopicMapError for a mapped topic that is missing, of the wrong type, empty,
    or whose frame has no known pose on the rover."""
    path = Path(bag)
    with closing(open_reader(path)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        _check_topics(path, topic_map, types)
        roles: dict[str, list[str]] = {}  # one topic may feed two sensors (an IMU and tilt)
        for name, sensor in topic_map.sensors.items():
            roles.setdefault(sensor.topic, []).append(name)
        # not read_records: it turns a contract topic into the contract's record, and a
        # topic map may name any topic for any sensor (a contract /imu/data as tilt, say)
        wanted = set(roles) | ({_TF_STATIC} if types.get(_TF_STATIC) == _TF_TYPE else set())
        streams: dict[str, list[Any]] = {n: [] for n in topic_map.sensors}
        static: list[TfMessage] = []
        for conn, stamp, msg in read_messages(reader, wanted):
            try:
                if conn.topic == _TF_STATIC:
                    static.append(from_ros(msg, TfMessage, stamp))
                    continue
                for name in roles[conn.topic]:
                    streams[name].append(from_ros(msg, _RECORD_TYPES[name], stamp))
            except BagFormatError as exc:
                raise BagFormatError(f"{exc} (topic {conn.topic} in bag {path})") from exc
    for name, records in streams.items():
        if not records:
            msg = (
                f"topic {topic_map.sensors[name].topic} (sensors.{name}) in bag {path} has no "
                f"messages; map a topic that has data in {topic_map.source}"
            )
            raise TopicMapError(msg)
        records.sort(key=lambda r: r.t_ns)  # header stamps; bags are in receive order
    gnss = [f for f in streams.get("gnss", []) if _has_fix(f)]
    origin = topic_map.sensors["gnss"].enu_origin if "gnss" in topic_map.sensors else None
    sensors = SensorSet(
        odometry=streams.get("odometry", ()),
        odometry_use=topic_map.sensors["odometry"].use
        if "odometry" in topic_map.sensors
        else frozenset({"twist"}),
        imu=streams.get("imu", ()),
        imu_use=topic_map.sensors["imu"].use if "imu" in topic_map.sensors else frozenset(),
        gnss=gnss,
        heading=streams.get("heading", ()),
        tilt=streams.get("tilt", ()),
        extrinsics=_extrinsics(path, topic_map, streams, static),
        enu_frame=None if origin is None else EnuFrame(Body.EARTH, *origin),  # NavSatFix: WGS84
    )
    counts = {n: len(gnss) if n == "gnss" else len(r) for n, r in streams.items()}
    return BagSensors(sensors, counts)
