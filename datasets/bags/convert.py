"""Records <-> ROS 2 messages, both directions, for every record type.

`to_ros(record, typestore)` builds a rosbags message object of the record's ROS
type; `from_ros(msg, record_type, bag_t_ns)` reads any object with the same
attribute layout (messages decoded from ROS 1 or ROS 2 bags, from any typestore)
back into a record. `bag_t_ns` is the message's bag stamp: it becomes `t_ns` for
types without a header (std_msgs/String, std_msgs/Bool).

Conventions (ARCHITECTURE.md, topic contract)
- Quaternions: records are (w, x, y, z), geometry_msgs/Quaternion is x, y, z, w.
- Orientation-only Imu (`Tilt`, `GnssHeading`): the quaternion is built from
  roll, pitch, yaw in ZYX order (yaw about z, then pitch about the new y, then
  roll about the new x); the unknown angle gets `UNKNOWN_VARIANCE_RAD2` on its
  diagonal of orientation_covariance (row-major about x, y, z), and element 0 of
  angular_velocity_covariance and linear_acceleration_covariance is -1, the
  message's documented "not provided".
- Float32 message fields (BatteryState, LaserScan, OccupancyGrid resolution,
  marker colours) round record values to float32.
"""

from __future__ import annotations

import keyword
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Final, NamedTuple

import numpy as np
from rosbags.interfaces import Nodetype
from sunsync.datasets import records as rec
from sunsync.datasets.errors import BagFormatError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: Variance given to an angle an orientation-only Imu does not measure (rad^2):
#: a standard deviation of 1000 rad, far beyond any angle, i.e. no information
#: (the contract asks for "a large variance"; the value is *assumed*).
UNKNOWN_VARIANCE_RAD2: Final = 1.0e6

#: sensor_msgs/Imu: "set element 0 of the associated covariance matrix to -1"
#: when a quantity is not provided (sensor_msgs/msg/Imu.msg comment).
NOT_PROVIDED: Final = -1.0

_NS_PER_S: Final = 1_000_000_000

# sensor_msgs/image_encodings.hpp: encoding -> (numpy dtype, channels)
_IMAGE_LAYOUT: Final[dict[rec.ImageEncoding, tuple[str, int]]] = {
    rec.ImageEncoding.MONO8: ("u1", 1),
    rec.ImageEncoding.MONO16: ("u2", 1),
    rec.ImageEncoding.RGB8: ("u1", 3),
    rec.ImageEncoding.BGR8: ("u1", 3),
    rec.ImageEncoding.DEPTH_32FC1: ("f4", 1),
}

_NUMERIC_DTYPE: Final[dict[str, str]] = {
    "bool": "bool",
    "byte": "uint8",
    "char": "uint8",
    "octet": "uint8",
    "int8": "int8",
    "uint8": "uint8",
    "int16": "int16",
    "uint16": "uint16",
    "int32": "int32",
    "uint32": "uint32",
    "int64": "int64",
    "uint64": "uint64",
    "float32": "float32",
    "float64": "float64",
}


# --- rotations (pure functions) -----------------------------------------------------


def quat_from_rpy(roll_rad: float, pitch_rad: float, yaw_rad: float) -> rec.Quat:
    """Unit quaternion (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll) (ZYX order,
    the aerospace / ROS tf2 `setRPY` convention; Diebel 2006, "Representing
    attitude", eq. 290)."""
    cr, sr = math.cos(roll_rad / 2.0), math.sin(roll_rad / 2.0)
    cp, sp = math.cos(pitch_rad / 2.0), math.sin(pitch_rad / 2.0)
    cy, sy = math.cos(yaw_rad / 2.0), math.sin(yaw_rad / 2.0)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def rpy_from_quat(quat_wxyz: Sequence[float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad of a quaternion, inverse of `quat_from_rpy`.

    Uses the rotation-matrix entries in homogeneous form (valid for any non-zero
    quaternion) and pitch = atan2(-R20, hypot(R00, R10)), which stays accurate
    near +/-90 degrees where asin(-R20) loses half its digits."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    r00 = w * w + x * x - y * y - z * z
    r10 = 2.0 * (x * y + w * z)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = w * w - x * x - y * y + z * z
    return (
        math.atan2(r21, r22),
        math.atan2(-r20, math.hypot(r00, r10)),
        math.atan2(r10, r00),
    )


# --- message construction -----------------------------------------------------------


def _default(typestore: Typestore, desc: Any) -> Any:
    """Zero value of a field description (rosbags fielddefs)."""
    node, spec = desc
    if node == Nodetype.BASE:
        base = spec[0]
        if base == "string":
            return ""
        if base == "bool":
            return False
        return 0.0 if base.startswith("float") else 0
    if node == Nodetype.NAME:
        return new_message(typestore, spec)
    sub, size = spec
    if sub[0] == Nodetype.BASE and sub[1][0] in _NUMERIC_DTYPE:
        return np.zeros(size if node == Nodetype.ARRAY else 0, dtype=_NUMERIC_DTYPE[sub[1][0]])
    if node == Nodetype.ARRAY:
        return [_default(typestore, sub) for _ in range(size)]
    return []


def new_message(typestore: Typestore, typename: str, **values: Any) -> Any:
    """A message of `typename` with `values` set and every other field zero."""
    cls = typestore.types[typename]
    _, fielddescs = typestore.fielddefs[typename]
    kwargs: dict[str, Any] = {}
    for ros_name, desc in fielddescs:
        name = f"{ros_name}_" if keyword.iskeyword(ros_name) else ros_name  # as rosbags does
        kwargs[name] = values.pop(name) if name in values else _default(typestore, desc)
    if values:
        msg = f"{typename} has no field(s) {sorted(values)}"
        raise TypeError(msg)
    return cls(**kwargs)


def _time(ts: Typestore, t_ns: int) -> Any:
    sec, nanosec = divmod(int(t_ns), _NS_PER_S)
    return new_message(ts, "builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def _header(ts: Typestore, t_ns: int, frame_id: str = "") -> Any:
    return new_message(ts, "std_msgs/msg/Header", stamp=_time(ts, t_ns), frame_id=frame_id)


def _t_ns(stamp: Any) -> int:
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


def _vec3(ts: Typestore, v: Sequence[float], typename: str = "geometry_msgs/msg/Vector3") -> Any:
    return new_message(ts, typename, x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quat(ts: Typestore, q: Sequence[float]) -> Any:
    w, x, y, z = (float(c) for c in q)
    return new_message(ts, "geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w)


def _pose(ts: Typestore, position: Sequence[float], quat_wxyz: Sequence[float]) -> Any:
    return new_message(
        ts,
        "geometry_msgs/msg/Pose",
        position=_vec3(ts, position, "geometry_msgs/msg/Point"),
        orientation=_quat(ts, quat_wxyz),
    )


def _xyz(v: Any) -> rec.Vec3:
    return (float(v.x), float(v.y), float(v.z))


def _wxyz(q: Any) -> rec.Quat:
    return (float(q.w), float(q.x), float(q.y), float(q.z))


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(values, dtype=np.float64).ravel())


def _array(values: Sequence[float], size: int, field: str, record: object) -> np.ndarray:
    out = np.asarray(values, dtype=np.float64).ravel()
    if out.size != size:
        msg = (
            f"{type(record).__name__}.{field} has {out.size} values; the message needs "
            f"{size} (row-major)"
        )
        raise BagFormatError(msg)
    return out


def _seq(values: Sequence[float]) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).ravel()


# --- one pair of functions per record type ------------------------------------------


def _clock_to(ts: Typestore, r: rec.Clock) -> Any:
    return new_message(ts, "rosgraph_msgs/msg/Clock", clock=_time(ts, r.t_ns))


def _clock_from(m: Any, bag_t_ns: int) -> rec.Clock:
    return rec.Clock(t_ns=_t_ns(m.clock))


def _tf_to(ts: Typestore, r: rec.TfMessage) -> Any:
    transforms = [
        new_message(
            ts,
            "geometry_msgs/msg/TransformStamped",
            header=_header(ts, t.t_ns, t.parent_frame_id),
            child_frame_id=t.child_frame_id,
            transform=new_message(
                ts,
                "geometry_msgs/msg/Transform",
                translation=_vec3(ts, t.translation_m),
                rotation=_quat(ts, t.quat_wxyz),
            ),
        )
        for t in r.transforms
    ]
    return new_message(ts, "tf2_msgs/msg/TFMessage", transforms=transforms)


def _tf_from(m: Any, bag_t_ns: int) -> rec.TfMessage:
    return rec.TfMessage(
        transforms=tuple(
            rec.TransformStamped(
                t_ns=_t_ns(t.header.stamp),
                parent_frame_id=t.header.frame_id,
                child_frame_id=t.child_frame_id,
                translation_m=_xyz(t.transform.translation),
                quat_wxyz=_wxyz(t.transform.rotation),
            )
            for t in m.transforms
        )
    )


def _image_to(ts: Typestore, r: rec.Image) -> Any:
    if not isinstance(r.encoding, rec.ImageEncoding):
        msg = f"Image.encoding is {r.encoding!r}; use a sunsync.datasets.records.ImageEncoding"
        raise BagFormatError(msg)
    kind, channels = _IMAGE_LAYOUT[r.encoding]
    pixels = r.pixels
    want_ndim = 2 if channels == 1 else 3
    if pixels.ndim != want_ndim or (channels > 1 and pixels.shape[2] != channels):
        msg = (
            f"Image.pixels has shape {pixels.shape}; {r.encoding.value} needs "
            f"{'(height, width)' if channels == 1 else f'(height, width, {channels})'}"
        )
        raise BagFormatError(msg)
    if pixels.dtype.kind + str(pixels.dtype.itemsize) != kind:
        msg = f"Image.pixels has dtype {pixels.dtype}; {r.encoding.value} needs {np.dtype(kind)}"
        raise BagFormatError(msg)
    little = pixels.dtype.newbyteorder("<")
    data = np.ascontiguousarray(pixels, dtype=little)
    height, width = pixels.shape[:2]
    return new_message(
        ts,
        "sensor_msgs/msg/Image",
        header=_header(ts, r.t_ns, r.frame_id),
        height=height,
        width=width,
        encoding=r.encoding.value,
        is_bigendian=0,
        step=width * channels * pixels.dtype.itemsize,
        data=np.frombuffer(data.tobytes(), dtype=np.uint8),
    )


def _image_from(m: Any, bag_t_ns: int) -> rec.Image:
    try:
        encoding = rec.ImageEncoding(m.encoding)
    except ValueError:
        known = ", ".join(e.value for e in rec.ImageEncoding)
        msg = f"sensor_msgs/Image encoding {m.encoding!r} is not supported; known: {known}"
        raise BagFormatError(msg) from None
    kind, channels = _IMAGE_LAYOUT[encoding]
    dtype = np.dtype(kind).newbyteorder(">" if m.is_bigendian else "<")
    height, width, step = int(m.height), int(m.width), int(m.step)
    row_bytes = width * channels * dtype.itemsize
    raw = np.asarray(m.data, dtype=np.uint8)
    if step < row_bytes or raw.size < height * step:
        msg = (
            f"sensor_msgs/Image {width}x{height} {m.encoding} has step {step} and "
            f"{raw.size} data bytes; it needs step >= {row_bytes} and {height * step} bytes"
        )
        raise BagFormatError(msg)
    rows = raw[: height * step].reshape(height, step)[:, :row_bytes]
    pixels = np.ascontiguousarray(rows).view(dtype).astype(dtype.newbyteorder("="))
    shape = (height, width) if channels == 1 else (height, width, channels)
    return rec.Image(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        encoding=encoding,
        pixels=pixels.reshape(shape),
    )


def _compressed_to(ts: Typestore, r: rec.CompressedImage) -> Any:
    return new_message(
        ts,
        "sensor_msgs/msg/CompressedImage",
        header=_header(ts, r.t_ns, r.frame_id),
        format=r.format,
        data=np.frombuffer(bytes(r.data), dtype=np.uint8),
    )


def _compressed_from(m: Any, bag_t_ns: int) -> rec.CompressedImage:
    return rec.CompressedImage(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        format=m.format,
        data=np.asarray(m.data, dtype=np.uint8).tobytes(),
    )


def _camera_info_to(ts: Typestore, r: rec.CameraInfo) -> Any:
    return new_message(
        ts,
        "sensor_msgs/msg/CameraInfo",
        header=_header(ts, r.t_ns, r.frame_id),
        height=r.height_px,
        width=r.width_px,
        distortion_model=r.distortion_model,
        d=_seq(r.distortion),
        k=_array(r.k, 9, "k", r),
        r=_array(r.r, 9, "r", r),
        p=_array(r.p, 12, "p", r),
    )


def _camera_info_from(m: Any, bag_t_ns: int) -> rec.CameraInfo:
    # ROS 1 names the arrays D, K, R, P; ROS 2 d, k, r, p.
    def get(name: str) -> Any:
        return getattr(m, name) if hasattr(m, name) else getattr(m, name.upper())

    return rec.CameraInfo(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        width_px=int(m.width),
        height_px=int(m.height),
        distortion_model=m.distortion_model,
        distortion=_floats(get("d")),
        k=_floats(get("k")),
        r=_floats(get("r")),
        p=_floats(get("p")),
    )


def _scan_to(ts: Typestore, r: rec.LaserScan) -> Any:
    return new_message(
        ts,
        "sensor_msgs/msg/LaserScan",
        header=_header(ts, r.t_ns, r.frame_id),
        angle_min=r.angle_min_rad,
        angle_max=r.angle_max_rad,
        angle_increment=r.angle_increment_rad,
        time_increment=r.time_increment_s,
        scan_time=r.scan_time_s,
        range_min=r.range_min_m,
        range_max=r.range_max_m,
        ranges=np.ascontiguousarray(r.ranges_m, dtype=np.float32).ravel(),
        intensities=np.ascontiguousarray(r.intensities, dtype=np.float32).ravel(),
    )


def _scan_from(m: Any, bag_t_ns: int) -> rec.LaserScan:
    return rec.LaserScan(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        angle_min_rad=float(m.angle_min),
        angle_max_rad=float(m.angle_max),
        angle_increment_rad=float(m.angle_increment),
        time_increment_s=float(m.time_increment),
        scan_time_s=float(m.scan_time),
        range_min_m=float(m.range_min),
        range_max_m=float(m.range_max),
        ranges_m=np.array(m.ranges, dtype=np.float32),
        intensities=np.array(m.intensities, dtype=np.float32),
    )


def _fix_to(ts: Typestore, r: rec.GnssFix) -> Any:
    status = new_message(
        ts,
        "sensor_msgs/msg/NavSatStatus",
        status=int(r.status),
        service=1,  # NavSatStatus.SERVICE_GPS
    )
    return new_message(
        ts,
        "sensor_msgs/msg/NavSatFix",
        header=_header(ts, r.t_ns, r.frame_id),
        status=status,
        latitude=r.latitude_deg,
        longitude=r.longitude_deg,
        altitude=r.altitude_m,
        position_covariance=_array(r.position_covariance_m2, 9, "position_covariance_m2", r),
        position_covariance_type=int(r.covariance_type),
    )


def _fix_from(m: Any, bag_t_ns: int) -> rec.GnssFix:
    return rec.GnssFix(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        latitude_deg=float(m.latitude),
        longitude_deg=float(m.longitude),
        altitude_m=float(m.altitude),
        position_covariance_m2=_floats(m.position_covariance),
        covariance_type=int(m.position_covariance_type),
        status=int(m.status.status),
    )


def _imu(
    ts: Typestore,
    t_ns: int,
    frame_id: str,
    quat_wxyz: Sequence[float],
    orientation_covariance: np.ndarray,
    angular_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    angular_velocity_covariance: np.ndarray | None = None,
    linear_acceleration: Sequence[float] = (0.0, 0.0, 0.0),
    linear_acceleration_covariance: np.ndarray | None = None,
) -> Any:
    not_provided = np.zeros(9)
    not_provided[0] = NOT_PROVIDED
    return new_message(
        ts,
        "sensor_msgs/msg/Imu",
        header=_header(ts, t_ns, frame_id),
        orientation=_quat(ts, quat_wxyz),
        orientation_covariance=orientation_covariance,
        angular_velocity=_vec3(ts, angular_velocity),
        angular_velocity_covariance=(
            not_provided if angular_velocity_covariance is None else angular_velocity_covariance
        ),
        linear_acceleration=_vec3(ts, linear_acceleration),
        linear_acceleration_covariance=(
            not_provided
            if linear_acceleration_covariance is None
            else linear_acceleration_covariance
        ),
    )


def _tilt_to(ts: Typestore, r: rec.Tilt) -> Any:
    cov = np.diag([r.variance_rad2, r.variance_rad2, UNKNOWN_VARIANCE_RAD2]).ravel()
    return _imu(ts, r.t_ns, r.frame_id, quat_from_rpy(r.roll_rad, r.pitch_rad, 0.0), cov)


def _tilt_from(m: Any, bag_t_ns: int) -> rec.Tilt:
    roll, pitch, _ = rpy_from_quat(_wxyz(m.orientation))
    return rec.Tilt(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        roll_rad=roll,
        pitch_rad=pitch,
        variance_rad2=float(m.orientation_covariance[0]),
    )


def _heading_to(ts: Typestore, r: rec.GnssHeading) -> Any:
    cov = np.diag([UNKNOWN_VARIANCE_RAD2, r.pitch_variance_rad2, r.yaw_variance_rad2]).ravel()
    return _imu(ts, r.t_ns, r.frame_id, quat_from_rpy(0.0, r.pitch_rad, r.yaw_rad), cov)


def _heading_from(m: Any, bag_t_ns: int) -> rec.GnssHeading:
    _, pitch, yaw = rpy_from_quat(_wxyz(m.orientation))
    return rec.GnssHeading(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        yaw_rad=yaw,
        pitch_rad=pitch,
        yaw_variance_rad2=float(m.orientation_covariance[8]),
        pitch_variance_rad2=float(m.orientation_covariance[4]),
    )


def _imu_to(ts: Typestore, r: rec.ImuSample) -> Any:
    orientation_cov = _array(r.orientation_covariance, 9, "orientation_covariance", r).copy()
    if r.quat_wxyz is None:
        orientation_cov[0] = NOT_PROVIDED
    return _imu(
        ts,
        r.t_ns,
        r.frame_id,
        (1.0, 0.0, 0.0, 0.0) if r.quat_wxyz is None else r.quat_wxyz,
        orientation_cov,
        r.angular_velocity_radps,
        _array(r.angular_velocity_covariance, 9, "angular_velocity_covariance", r),
        r.linear_acceleration_mps2,
        _array(r.linear_acceleration_covariance, 9, "linear_acceleration_covariance", r),
    )


def _imu_from(m: Any, bag_t_ns: int) -> rec.ImuSample:
    orientation_cov = _floats(m.orientation_covariance)
    return rec.ImuSample(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        quat_wxyz=None if orientation_cov[0] == NOT_PROVIDED else _wxyz(m.orientation),
        orientation_covariance=orientation_cov,
        angular_velocity_radps=_xyz(m.angular_velocity),
        angular_velocity_covariance=_floats(m.angular_velocity_covariance),
        linear_acceleration_mps2=_xyz(m.linear_acceleration),
        linear_acceleration_covariance=_floats(m.linear_acceleration_covariance),
    )


def _joints_to(ts: Typestore, r: rec.JointStates) -> Any:
    return new_message(
        ts,
        "sensor_msgs/msg/JointState",
        header=_header(ts, r.t_ns),
        name=list(r.names),
        position=_seq(r.positions),
        velocity=_seq(r.velocities),
        effort=_seq(r.efforts),
    )


def _joints_from(m: Any, bag_t_ns: int) -> rec.JointStates:
    return rec.JointStates(
        t_ns=_t_ns(m.header.stamp),
        names=tuple(m.name),
        positions=_floats(m.position),
        velocities=_floats(m.velocity),
        efforts=_floats(m.effort),
    )


def _odom_to(ts: Typestore, r: rec.Odometry) -> Any:
    pose = new_message(
        ts,
        "geometry_msgs/msg/PoseWithCovariance",
        pose=_pose(ts, r.position_m, r.quat_wxyz),
        covariance=_array(r.pose_covariance, 36, "pose_covariance", r),
    )
    twist = new_message(
        ts,
        "geometry_msgs/msg/TwistWithCovariance",
        twist=new_message(
            ts,
            "geometry_msgs/msg/Twist",
            linear=_vec3(ts, r.linear_velocity_mps),
            angular=_vec3(ts, r.angular_velocity_radps),
        ),
        covariance=_array(r.twist_covariance, 36, "twist_covariance", r),
    )
    return new_message(
        ts,
        "nav_msgs/msg/Odometry",
        header=_header(ts, r.t_ns, r.frame_id),
        child_frame_id=r.child_frame_id,
        pose=pose,
        twist=twist,
    )


def _odom_from(m: Any, bag_t_ns: int) -> rec.Odometry:
    return rec.Odometry(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        child_frame_id=m.child_frame_id,
        position_m=_xyz(m.pose.pose.position),
        quat_wxyz=_wxyz(m.pose.pose.orientation),
        linear_velocity_mps=_xyz(m.twist.twist.linear),
        angular_velocity_radps=_xyz(m.twist.twist.angular),
        pose_covariance=_floats(m.pose.covariance),
        twist_covariance=_floats(m.twist.covariance),
    )


def _arc_to(ts: Typestore, r: rec.CmdArc) -> Any:
    twist = new_message(
        ts,
        "geometry_msgs/msg/Twist",
        linear=_vec3(ts, (r.speed_mps, 0.0, 0.0)),
        angular=_vec3(ts, (0.0, 0.0, r.yaw_rate_radps)),
    )
    return new_message(
        ts,
        "geometry_msgs/msg/TwistStamped",
        header=_header(ts, r.t_ns, r.frame_id),
        twist=twist,
    )


def _arc_from(m: Any, bag_t_ns: int) -> rec.CmdArc:
    return rec.CmdArc(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        speed_mps=float(m.twist.linear.x),
        yaw_rate_radps=float(m.twist.angular.z),
    )


def _battery_to(ts: Typestore, r: rec.BatteryState) -> Any:
    nan = float("nan")  # BatteryState.msg: unmeasured fields are NaN
    return new_message(
        ts,
        "sensor_msgs/msg/BatteryState",
        header=_header(ts, r.t_ns),
        voltage=r.voltage_v,
        temperature=nan,
        current=r.current_a,
        charge=r.charge_ah,
        capacity=r.capacity_ah,
        design_capacity=nan,
        percentage=r.percentage,
        power_supply_status=0,  # POWER_SUPPLY_STATUS_UNKNOWN
        power_supply_health=0,  # POWER_SUPPLY_HEALTH_UNKNOWN
        power_supply_technology=0,  # POWER_SUPPLY_TECHNOLOGY_UNKNOWN
        present=True,
        location=r.bus,
    )


def _battery_from(m: Any, bag_t_ns: int) -> rec.BatteryState:
    return rec.BatteryState(
        t_ns=_t_ns(m.header.stamp),
        bus=m.location,
        voltage_v=float(m.voltage),
        current_a=float(m.current),
        charge_ah=float(m.charge),
        capacity_ah=float(m.capacity),
        percentage=float(m.percentage),
    )


def _power_to(ts: Typestore, r: rec.PowerTelemetry) -> Any:
    return new_message(
        ts,
        "sunsync_msgs/msg/PowerTelemetry",
        header=_header(ts, r.t_ns),
        array_input_w=_array(r.array_input_w, 2, "array_input_w", r),
        mppt_output_w=_array(r.mppt_output_w, 2, "mppt_output_w", r),
        load_w=r.load_w,
        locomotion_w=r.locomotion_w,
    )


def _power_from(m: Any, bag_t_ns: int) -> rec.PowerTelemetry:
    a_in, b_in = _floats(m.array_input_w)
    a_out, b_out = _floats(m.mppt_output_w)
    return rec.PowerTelemetry(
        t_ns=_t_ns(m.header.stamp),
        array_input_w=(a_in, b_in),
        mppt_output_w=(a_out, b_out),
        load_w=float(m.load_w),
        locomotion_w=float(m.locomotion_w),
    )


def _hardware_to(ts: Typestore, r: rec.HardwareStatus) -> Any:
    enabled = np.asarray(r.amplifiers_enabled, dtype=bool).ravel()
    if enabled.size != 4:
        msg = f"HardwareStatus.amplifiers_enabled has {enabled.size} values; it needs 4"
        raise BagFormatError(msg)
    return new_message(
        ts,
        "sunsync_msgs/msg/HardwareStatus",
        header=_header(ts, r.t_ns),
        axle_limit_switch=bool(r.axle_limit_switch),
        amplifier_enabled=enabled,
        motor_current_a=_array(r.motor_currents_a, 4, "motor_currents_a", r),
        temperature_names=[name for name, _ in r.temperatures_c],
        temperature_c=np.array([value for _, value in r.temperatures_c], dtype=np.float64),
    )


def _hardware_from(m: Any, bag_t_ns: int) -> rec.HardwareStatus:
    e = [bool(v) for v in m.amplifier_enabled]
    c = _floats(m.motor_current_a)
    return rec.HardwareStatus(
        t_ns=_t_ns(m.header.stamp),
        axle_limit_switch=bool(m.axle_limit_switch),
        amplifiers_enabled=(e[0], e[1], e[2], e[3]),
        motor_currents_a=(c[0], c[1], c[2], c[3]),
        temperatures_c=tuple(zip(m.temperature_names, _floats(m.temperature_c), strict=True)),
    )


def _grid_to(ts: Typestore, r: rec.OccupancyGrid) -> Any:
    cells = r.cells
    if cells.ndim != 2 or cells.dtype != np.int8:
        msg = (
            f"OccupancyGrid.cells has shape {cells.shape} and dtype {cells.dtype}; "
            "it needs a 2-D int8 array (height, width)"
        )
        raise BagFormatError(msg)
    height, width = cells.shape
    info = new_message(
        ts,
        "nav_msgs/msg/MapMetaData",
        map_load_time=_time(ts, r.t_ns),
        resolution=r.resolution_m,
        width=width,
        height=height,
        origin=_pose(ts, r.origin_position_m, r.origin_quat_wxyz),
    )
    return new_message(
        ts,
        "nav_msgs/msg/OccupancyGrid",
        header=_header(ts, r.t_ns, r.frame_id),
        info=info,
        data=np.ascontiguousarray(cells).ravel(),
    )


def _grid_from(m: Any, bag_t_ns: int) -> rec.OccupancyGrid:
    height, width = int(m.info.height), int(m.info.width)
    data = np.asarray(m.data, dtype=np.int8)
    if data.size != height * width:
        msg = f"nav_msgs/OccupancyGrid {width}x{height} has {data.size} cells"
        raise BagFormatError(msg)
    return rec.OccupancyGrid(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        resolution_m=float(m.info.resolution),
        origin_position_m=_xyz(m.info.origin.position),
        origin_quat_wxyz=_wxyz(m.info.origin.orientation),
        cells=data.reshape(height, width).copy(),
    )


def _pose_stamped_to(ts: Typestore, p: rec.PoseStamped) -> Any:
    return new_message(
        ts,
        "geometry_msgs/msg/PoseStamped",
        header=_header(ts, p.t_ns, p.frame_id),
        pose=_pose(ts, p.position_m, p.quat_wxyz),
    )


def _path_to(ts: Typestore, r: rec.Path) -> Any:
    return new_message(
        ts,
        "nav_msgs/msg/Path",
        header=_header(ts, r.t_ns, r.frame_id),
        poses=[_pose_stamped_to(ts, p) for p in r.poses],
    )


def _path_from(m: Any, bag_t_ns: int) -> rec.Path:
    return rec.Path(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        poses=tuple(
            rec.PoseStamped(
                t_ns=_t_ns(p.header.stamp),
                frame_id=p.header.frame_id,
                position_m=_xyz(p.pose.position),
                quat_wxyz=_wxyz(p.pose.orientation),
            )
            for p in m.poses
        ),
    )


def _waypoints_to(ts: Typestore, r: rec.PlanWaypoints) -> Any:
    return new_message(
        ts,
        "sunsync_msgs/msg/PlanWaypoints",
        header=_header(ts, r.t_ns, r.frame_id),
        waypoints=[
            new_message(
                ts,
                "sunsync_msgs/msg/PlanWaypoint",
                stamp=_time(ts, w.t_ns),
                x_m=w.x_m,
                y_m=w.y_m,
                speed_mps=w.speed_mps,
                energy_wh=w.energy_wh,
                action=w.action,
            )
            for w in r.waypoints
        ],
    )


def _waypoints_from(m: Any, bag_t_ns: int) -> rec.PlanWaypoints:
    return rec.PlanWaypoints(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        waypoints=tuple(
            rec.PlanWaypoint(
                t_ns=_t_ns(w.stamp),
                x_m=float(w.x_m),
                y_m=float(w.y_m),
                speed_mps=float(w.speed_mps),
                energy_wh=float(w.energy_wh),
                action=w.action,
            )
            for w in m.waypoints
        ),
    )


def _executive_to(ts: Typestore, r: rec.ExecutiveStatus) -> Any:
    return new_message(
        ts,
        "sunsync_msgs/msg/ExecutiveStatus",
        header=_header(ts, r.t_ns),
        goal_index=int(r.goal_index),
        schedule_slack_s=r.schedule_slack_s,
        energy_margin_wh=r.energy_margin_wh,
        replans=int(r.replans),
    )


def _executive_from(m: Any, bag_t_ns: int) -> rec.ExecutiveStatus:
    return rec.ExecutiveStatus(
        t_ns=_t_ns(m.header.stamp),
        goal_index=int(m.goal_index),
        schedule_slack_s=float(m.schedule_slack_s),
        energy_margin_wh=float(m.energy_margin_wh),
        replans=int(m.replans),
    )


def _bumper_to(ts: Typestore, r: rec.BumperEvent) -> Any:
    range_m, bearing_rad = r.nearest_range_m, r.nearest_bearing_rad
    return new_message(
        ts,
        "sunsync_msgs/msg/BumperEvent",
        header=_header(ts, r.t_ns, r.frame_id),
        obstacle=range_m is not None,
        range_m=0.0 if range_m is None else float(range_m),
        bearing_rad=0.0 if range_m is None or bearing_rad is None else float(bearing_rad),
        stop=bool(r.stop),
    )


def _bumper_from(m: Any, bag_t_ns: int) -> rec.BumperEvent:
    obstacle = bool(m.obstacle)
    return rec.BumperEvent(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        stop=bool(m.stop),
        nearest_range_m=float(m.range_m) if obstacle else None,
        nearest_bearing_rad=float(m.bearing_rad) if obstacle else None,
    )


def _operator_to(ts: Typestore, r: rec.OperatorCommand) -> Any:
    wheels = r.wheel_speeds_radps
    return new_message(
        ts,
        "sunsync_msgs/msg/OperatorCommand",
        header=_header(ts, r.t_ns),
        requested_mode="" if r.requested_mode is None else r.requested_mode.name,
        has_arc=r.arc is not None,
        speed_mps=0.0 if r.arc is None else r.arc.speed_mps,
        yaw_rate_radps=0.0 if r.arc is None else r.arc.yaw_rate_radps,
        has_wheel_speeds=wheels is not None,
        wheel_speeds_radps=(
            np.zeros(4) if wheels is None else _array(wheels, 4, "wheel_speeds_radps", r)
        ),
    )


def _mode(name: str) -> rec.AutonomyMode:
    """AutonomyMode from its NAME (what the bag carries) or, leniently, its value."""
    try:
        return rec.AutonomyMode[name]
    except KeyError:
        pass
    try:
        return rec.AutonomyMode(name)
    except ValueError:
        known = ", ".join(m.name for m in rec.AutonomyMode)
        msg = f"autonomy mode {name!r} is not an AutonomyMode name; known: {known}"
        raise BagFormatError(msg) from None


def _operator_from(m: Any, bag_t_ns: int) -> rec.OperatorCommand:
    w = _floats(m.wheel_speeds_radps)
    return rec.OperatorCommand(
        t_ns=_t_ns(m.header.stamp),
        requested_mode=_mode(m.requested_mode) if m.requested_mode else None,
        arc=(rec.TeleopArc(float(m.speed_mps), float(m.yaw_rate_radps)) if m.has_arc else None),
        wheel_speeds_radps=(w[0], w[1], w[2], w[3]) if m.has_wheel_speeds else None,
    )


def _mode_to(ts: Typestore, r: rec.AutonomyModeState) -> Any:
    return new_message(ts, "std_msgs/msg/String", data=r.mode.name)


def _mode_from(m: Any, bag_t_ns: int) -> rec.AutonomyModeState:
    return rec.AutonomyModeState(t_ns=bag_t_ns, mode=_mode(m.data))


def _link_to(ts: Typestore, r: rec.LinkState) -> Any:
    return new_message(ts, "std_msgs/msg/Bool", data=bool(r.up))


def _link_from(m: Any, bag_t_ns: int) -> rec.LinkState:
    return rec.LinkState(t_ns=bag_t_ns, up=bool(m.data))


def _diagnostics_to(ts: Typestore, r: rec.Diagnostics) -> Any:
    statuses = [
        new_message(
            ts,
            "diagnostic_msgs/msg/DiagnosticStatus",
            level=int(s.level),
            name=s.name,
            message=s.message,
            hardware_id=s.hardware_id,
            values=[
                new_message(ts, "diagnostic_msgs/msg/KeyValue", key=k, value=v) for k, v in s.values
            ],
        )
        for s in r.statuses
    ]
    return new_message(
        ts,
        "diagnostic_msgs/msg/DiagnosticArray",
        header=_header(ts, r.t_ns),
        status=statuses,
    )


def _diagnostics_from(m: Any, bag_t_ns: int) -> rec.Diagnostics:
    return rec.Diagnostics(
        t_ns=_t_ns(m.header.stamp),
        statuses=tuple(
            rec.DiagnosticStatus(
                name=s.name,
                level=int(s.level),
                message=s.message,
                hardware_id=s.hardware_id,
                values=tuple((kv.key, kv.value) for kv in s.values),
            )
            for s in m.status
        ),
    )


# visualization_msgs/Marker constants (Marker.msg)
_MARKER_CYLINDER: Final = 3
_MARKER_ADD: Final = 0
_MARKER_DELETEALL: Final = 3
_ROCK_NS: Final = "rocks"
_ROCK_RGBA: Final = (0.55, 0.5, 0.45, 1.0)  # grey-brown, for viewers only


def _rocks_to(ts: Typestore, r: rec.RockList) -> Any:
    def header() -> Any:
        return _header(ts, r.t_ns, r.frame_id)

    delete_all = new_message(
        ts,
        "visualization_msgs/msg/Marker",
        header=header(),
        ns=_ROCK_NS,
        action=_MARKER_DELETEALL,
    )
    red, green, blue, alpha = _ROCK_RGBA
    markers = [delete_all] + [
        new_message(
            ts,
            "visualization_msgs/msg/Marker",
            header=header(),
            ns=_ROCK_NS,
            id=int(rock.rock_id),
            type=_MARKER_CYLINDER,
            action=_MARKER_ADD,
            pose=_pose(ts, rock.position_m, (1.0, 0.0, 0.0, 0.0)),
            scale=_vec3(ts, (rock.diameter_m, rock.diameter_m, rock.height_m)),
            color=new_message(ts, "std_msgs/msg/ColorRGBA", r=red, g=green, b=blue, a=alpha),
        )
        for rock in r.rocks
    ]
    return new_message(ts, "visualization_msgs/msg/MarkerArray", markers=markers)


def _rocks_from(m: Any, bag_t_ns: int) -> rec.RockList:
    markers = list(m.markers)
    first = markers[0] if markers else None
    return rec.RockList(
        t_ns=_t_ns(first.header.stamp) if first is not None else bag_t_ns,
        frame_id=first.header.frame_id if first is not None else "",
        rocks=tuple(
            rec.Rock(
                rock_id=int(k.id),
                position_m=_xyz(k.pose.position),
                diameter_m=float(k.scale.x),
                height_m=float(k.scale.z),
            )
            for k in markers
            if int(k.action) == _MARKER_ADD
        ),
    )


def _contact_to(ts: Typestore, r: rec.Contact) -> Any:
    return new_message(
        ts,
        "sunsync_msgs/msg/Contact",
        header=_header(ts, r.t_ns, r.frame_id),
        body_a=r.body_a,
        body_b=r.body_b,
        position=_vec3(ts, r.position_m, "geometry_msgs/msg/Point"),
        normal=_vec3(ts, r.normal),
        normal_force_n=r.normal_force_n,
        penetration_m=r.penetration_m,
    )


def _contact_from(m: Any, bag_t_ns: int) -> rec.Contact:
    return rec.Contact(
        t_ns=_t_ns(m.header.stamp),
        frame_id=m.header.frame_id,
        body_a=m.body_a,
        body_b=m.body_b,
        position_m=_xyz(m.position),
        normal=_xyz(m.normal),
        normal_force_n=float(m.normal_force_n),
        penetration_m=float(m.penetration_m),
    )


# --- the table and the public functions ---------------------------------------------


class Converter(NamedTuple):
    """How one record type maps onto its ROS type, both ways."""

    ros_type: str
    to_ros: Callable[[Typestore, Any], Any]
    from_ros: Callable[[Any, int], Any]


CONVERTERS: Final[dict[type, Converter]] = {
    rec.Clock: Converter("rosgraph_msgs/msg/Clock", _clock_to, _clock_from),
    rec.TfMessage: Converter("tf2_msgs/msg/TFMessage", _tf_to, _tf_from),
    rec.Image: Converter("sensor_msgs/msg/Image", _image_to, _image_from),
    rec.CompressedImage: Converter(
        "sensor_msgs/msg/CompressedImage", _compressed_to, _compressed_from
    ),
    rec.CameraInfo: Converter("sensor_msgs/msg/CameraInfo", _camera_info_to, _camera_info_from),
    rec.LaserScan: Converter("sensor_msgs/msg/LaserScan", _scan_to, _scan_from),
    rec.GnssFix: Converter("sensor_msgs/msg/NavSatFix", _fix_to, _fix_from),
    rec.GnssHeading: Converter("sensor_msgs/msg/Imu", _heading_to, _heading_from),
    rec.Tilt: Converter("sensor_msgs/msg/Imu", _tilt_to, _tilt_from),
    rec.ImuSample: Converter("sensor_msgs/msg/Imu", _imu_to, _imu_from),
    rec.JointStates: Converter("sensor_msgs/msg/JointState", _joints_to, _joints_from),
    rec.Odometry: Converter("nav_msgs/msg/Odometry", _odom_to, _odom_from),
    rec.CmdArc: Converter("geometry_msgs/msg/TwistStamped", _arc_to, _arc_from),
    rec.BatteryState: Converter("sensor_msgs/msg/BatteryState", _battery_to, _battery_from),
    rec.PowerTelemetry: Converter("sunsync_msgs/msg/PowerTelemetry", _power_to, _power_from),
    rec.HardwareStatus: Converter("sunsync_msgs/msg/HardwareStatus", _hardware_to, _hardware_from),
    rec.OccupancyGrid: Converter("nav_msgs/msg/OccupancyGrid", _grid_to, _grid_from),
    rec.Path: Converter("nav_msgs/msg/Path", _path_to, _path_from),
    rec.PlanWaypoints: Converter("sunsync_msgs/msg/PlanWaypoints", _waypoints_to, _waypoints_from),
    rec.ExecutiveStatus: Converter(
        "sunsync_msgs/msg/ExecutiveStatus", _executive_to, _executive_from
    ),
    rec.BumperEvent: Converter("sunsync_msgs/msg/BumperEvent", _bumper_to, _bumper_from),
    rec.OperatorCommand: Converter(
        "sunsync_msgs/msg/OperatorCommand", _operator_to, _operator_from
    ),
    rec.AutonomyModeState: Converter("std_msgs/msg/String", _mode_to, _mode_from),
    rec.LinkState: Converter("std_msgs/msg/Bool", _link_to, _link_from),
    rec.Diagnostics: Converter(
        "diagnostic_msgs/msg/DiagnosticArray", _diagnostics_to, _diagnostics_from
    ),
    rec.RockList: Converter("visualization_msgs/msg/MarkerArray", _rocks_to, _rocks_from),
    rec.Contact: Converter("sunsync_msgs/msg/Contact", _contact_to, _contact_from),
}


def _converter(record_type: type) -> Converter:
    try:
        return CONVERTERS[record_type]
    except KeyError:
        known = ", ".join(sorted(t.__name__ for t in CONVERTERS))
        msg = f"{record_type.__name__} is not a bag record type; known: {known}"
        raise BagFormatError(msg) from None


def ros_type_of(record_type: type) -> str:
    """The ROS 2 message type name a record type is written as."""
    return _converter(record_type).ros_type


def to_ros(record: object, typestore: Typestore) -> Any:
    """The rosbags message (of `typestore`) for `record`.

    Raises BagFormatError when the record's type has no ROS mapping or a field
    has the wrong size, shape or dtype for its message."""
    return _converter(type(record)).to_ros(typestore, record)


def from_ros(msg: Any, record_type: type, bag_t_ns: int) -> Any:
    """`record_type` read from a decoded message; `bag_t_ns` is its bag stamp.

    Raises BagFormatError when the message does not fit the record (missing
    attributes, an unknown image encoding or autonomy mode)."""
    conv = _converter(record_type)
    try:
        return conv.from_ros(msg, bag_t_ns)
    except (AttributeError, TypeError, ValueError, IndexError) as exc:
        got = getattr(msg, "__msgtype__", type(msg).__name__)
        text = (
            f"cannot read a {record_type.__name__} from a {got} message ({exc}); "
            f"a {record_type.__name__} is stored as {conv.ros_type}"
        )
        raise BagFormatError(text) from exc


def bag_stamp_ns(record: object) -> int | None:
    """The bag stamp a record is written with: its `t_ns`, or for a TfMessage the
    latest transform stamp (None when it has no transforms)."""
    if isinstance(record, rec.TfMessage):
        return max((t.t_ns for t in record.transforms), default=None)
    t_ns = getattr(record, "t_ns", None)
    return None if t_ns is None else int(t_ns)
