"""The record types every subsystem speaks.

One frozen dataclass per row of the topic contract (ARCHITECTURE.md), plus the
small records they are built of. The robot stack sees these records, never the
simulator and never a ROS message; `sunsync.datasets.bags` converts them to and
from standard ROS 2 messages.

Conventions
- Stamps are `t_ns: int`, nanoseconds since the Unix epoch (UTC), as ROS stamps.
- Units are in field names (`speed_mps`, `yaw_rate_radps`, `energy_wh`); angles
  are radians; frames follow REP-103/105 (`map` is ENU).
- Quaternions are `(w, x, y, z)` (`quat_wxyz`); ROS messages store x, y, z, w.
- Small vectors and covariances are tuples of floats; covariances are row-major
  (3 x 3 -> 9 values, 6 x 6 -> 36 values), as in the ROS messages.
- Bulk data (image pixels, scan ranges, grid cells) are numpy arrays. Records
  holding arrays make them read-only views (no copy) and define `__eq__` that
  compares arrays by dtype, shape and value (NaN equal to NaN), so that
  `read == written` works in tests; such records are not hashable.
- Constructors do not validate; the bag writer checks shapes and dtypes at the
  boundary and raises `BagFormatError` naming the field.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (w, x, y, z)

#: Order of the four wheels / motors in every 4-element tuple below.
WHEEL_ORDER: tuple[str, str, str, str] = ("front_left", "front_right", "rear_left", "rear_right")


class AutonomyMode(enum.Enum):
    """Sliding-autonomy operating modes; `/autonomy/mode` carries the NAME."""

    AUTONOMOUS = "autonomous"
    SAFEGUARDED_TELEOP = "safeguarded_teleop"
    MONITORED_TELEOP = "monitored_teleop"


class DiagnosticLevel(enum.IntEnum):
    """`diagnostic_msgs/DiagnosticStatus` levels (the message's constants)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


class ImageEncoding(enum.Enum):
    """`sensor_msgs/Image` encodings a record can hold (names from
    sensor_msgs/image_encodings.hpp). The contract uses MONO8 for stereo and
    DEPTH_32FC1 (metres) for `/ground_truth/depth`."""

    MONO8 = "mono8"
    MONO16 = "mono16"
    RGB8 = "rgb8"
    BGR8 = "bgr8"
    DEPTH_32FC1 = "32FC1"


def _readonly(values: Any, dtype: Any = None) -> np.ndarray:
    """A read-only view of `values` (no copy when it is already an array of
    that dtype); the caller's array keeps its own flags."""
    view = np.asarray(values, dtype=dtype).view()
    view.flags.writeable = False
    return view


def _values_equal(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
            return False
        if a.dtype != b.dtype or a.shape != b.shape:
            return False
        nan_ok = a.dtype.kind in "fc"
        return bool(np.array_equal(a, b, equal_nan=nan_ok))
    return a == b


class _ArrayRecord:
    """Equality for records with numpy fields: field by field, arrays by
    dtype, shape and value (NaN == NaN)."""

    __hash__ = None  # type: ignore[assignment]

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(
            _values_equal(getattr(self, f.name), getattr(other, f.name))
            for f in fields(self)  # type: ignore[arg-type]
        )


# --- time and transforms ----------------------------------------------------------


@dataclass(frozen=True)
class Clock:
    """`/clock`: simulation time."""

    t_ns: int


@dataclass(frozen=True)
class TransformStamped:
    """Pose of `child_frame_id` in `parent_frame_id` (maps child coordinates into parent)."""

    t_ns: int
    parent_frame_id: str
    child_frame_id: str
    translation_m: Vec3
    quat_wxyz: Quat


@dataclass(frozen=True)
class TfMessage:
    """`/tf` and `/tf_static`. Its bag stamp is the latest transform's stamp."""

    transforms: tuple[TransformStamped, ...]


# --- cameras and laser --------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Image(_ArrayRecord):
    """`/stereo/{left,right}/image_raw` (mono8) and `/ground_truth/depth` (32FC1, metres).

    `pixels` is (height, width) for one channel, (height, width, 3) for rgb8/bgr8;
    dtype uint8 (mono8, rgb8, bgr8), uint16 (mono16) or float32 (32FC1).
    Row 0 is the top of the image, as sensor_msgs/Image."""

    t_ns: int
    frame_id: str
    encoding: ImageEncoding
    pixels: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "pixels", _readonly(self.pixels))


@dataclass(frozen=True)
class CompressedImage:
    """`/stereo/{left,right}/image_raw/compressed`: encoded bytes; `format` is
    "jpeg" or "png" (image_transport's "mono8; jpeg compressed mono8" also reads)."""

    t_ns: int
    frame_id: str
    format: str
    data: bytes


@dataclass(frozen=True)
class CameraInfo:
    """`/stereo/{left,right}/camera_info`: calibration as sensor_msgs/CameraInfo.

    `k` (3 x 3 intrinsics), `r` (3 x 3 rectification) and `p` (3 x 4 projection)
    are row-major, in pixels; `distortion` holds the model's coefficients
    (plumb_bob: k1 k2 t1 t2 k3)."""

    t_ns: int
    frame_id: str
    width_px: int
    height_px: int
    distortion_model: str
    distortion: tuple[float, ...]
    k: tuple[float, ...]
    r: tuple[float, ...]
    p: tuple[float, ...]


@dataclass(frozen=True, eq=False)
class LaserScan(_ArrayRecord):
    """`/scan`: a planar laser scan as sensor_msgs/LaserScan.

    The message stores every scalar and array as float32, so values come back
    rounded to float32. Beam i points at angle_min_rad + i * angle_increment_rad,
    counter-clockwise about z of `frame_id`; out-of-range beams are inf or NaN."""

    t_ns: int
    frame_id: str
    angle_min_rad: float
    angle_max_rad: float
    angle_increment_rad: float
    time_increment_s: float
    scan_time_s: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray  # float32 (n,)
    intensities: np.ndarray  # float32 (n,) or (0,)

    def __post_init__(self) -> None:
        object.__setattr__(self, "ranges_m", _readonly(self.ranges_m, np.float32))
        object.__setattr__(self, "intensities", _readonly(self.intensities, np.float32))


# --- pose sensors -------------------------------------------------------------------


@dataclass(frozen=True)
class GnssFix:
    """`/gnss/fix`: dGPS position (sensor_msgs/NavSatFix)."""

    t_ns: int
    frame_id: str
    latitude_deg: float
    longitude_deg: float
    altitude_m: float
    position_covariance_m2: tuple[float, ...]  # 9, row-major, ENU (as NavSatFix)
    covariance_type: int = 3  # NavSatFix.COVARIANCE_TYPE_KNOWN
    status: int = 2  # NavSatStatus.STATUS_GBAS_FIX (differential)


@dataclass(frozen=True)
class GnssHeading:
    """`/gnss/heading`: dual-antenna heading and pitch, as an orientation-only
    sensor_msgs/Imu. `yaw_rad` is ENU (REP-103: 0 = east, counter-clockwise),
    not a compass heading; roll is unknown (large variance in the message)."""

    t_ns: int
    frame_id: str
    yaw_rad: float
    pitch_rad: float
    yaw_variance_rad2: float
    pitch_variance_rad2: float


@dataclass(frozen=True)
class Tilt:
    """`/tilt`: tilt-sensor roll and pitch, as an orientation-only sensor_msgs/Imu;
    yaw is unknown (large variance in the message)."""

    t_ns: int
    frame_id: str
    roll_rad: float
    pitch_rad: float
    variance_rad2: float  # of roll and of pitch


@dataclass(frozen=True)
class ImuSample:
    """`/imu/data`: gyro and accelerometer (sensor_msgs/Imu).

    `quat_wxyz` is None when the IMU gives no orientation; the message then
    carries -1 in element 0 of orientation_covariance (its documented "not
    provided"), so such a record's `orientation_covariance[0]` should be -1."""

    t_ns: int
    frame_id: str
    quat_wxyz: Quat | None
    orientation_covariance: tuple[float, ...]  # 9, rad^2
    angular_velocity_radps: Vec3
    angular_velocity_covariance: tuple[float, ...]  # 9, (rad/s)^2
    linear_acceleration_mps2: Vec3
    linear_acceleration_covariance: tuple[float, ...]  # 9, (m/s^2)^2


@dataclass(frozen=True)
class JointStates:
    """`/joint_states`: wheel positions (from encoder ticks), velocities and
    efforts; axle yaw and roll. Units per joint type, as sensor_msgs/JointState:
    rad, rad/s, N m for revolute joints."""

    t_ns: int
    names: tuple[str, ...]
    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    efforts: tuple[float, ...]


@dataclass(frozen=True)
class Odometry:
    """`/wheel_odom`, `/localization/odometry`, `/ground_truth/odometry`
    (nav_msgs/Odometry): pose of `child_frame_id` in `frame_id`."""

    t_ns: int
    frame_id: str
    child_frame_id: str
    position_m: Vec3
    quat_wxyz: Quat
    linear_velocity_mps: Vec3  # in child frame, as nav_msgs/Odometry
    angular_velocity_radps: Vec3  # in child frame
    pose_covariance: tuple[float, ...]  # 36, row-major (x y z rx ry rz)
    twist_covariance: tuple[float, ...]  # 36, row-major


@dataclass(frozen=True)
class PoseStamped:
    t_ns: int
    frame_id: str
    position_m: Vec3
    quat_wxyz: Quat


# --- commands, power, hardware --------------------------------------------------------


@dataclass(frozen=True)
class CmdArc:
    """`/cmd_arc`: the navigator's arc as geometry_msgs/TwistStamped
    (linear.x = v, angular.z = v / R, R as in ARCHITECTURE.md)."""

    t_ns: int
    frame_id: str
    speed_mps: float
    yaw_rate_radps: float


@dataclass(frozen=True)
class BatteryState:
    """`/power/bus_a`, `/power/bus_b` (sensor_msgs/BatteryState, `location` = bus).

    The message stores these as float32, so values come back rounded to float32.
    `percentage` is a fraction 0..1, as ROS."""

    t_ns: int
    bus: str
    voltage_v: float
    current_a: float  # positive charging, negative discharging (ROS convention)
    charge_ah: float
    capacity_ah: float
    percentage: float


@dataclass(frozen=True)
class PowerTelemetry:
    """`/power/telemetry` (sunsync_msgs/PowerTelemetry); pairs are (array/bus A, B)."""

    t_ns: int
    array_input_w: tuple[float, float]
    mppt_output_w: tuple[float, float]
    load_w: float
    locomotion_w: float


@dataclass(frozen=True)
class HardwareStatus:
    """`/hardware/status` (sunsync_msgs/HardwareStatus). 4-tuples follow WHEEL_ORDER;
    `temperatures_c` pairs a sensor name with its temperature (degrees C)."""

    t_ns: int
    axle_limit_switch: bool
    amplifiers_enabled: tuple[bool, bool, bool, bool]
    motor_currents_a: tuple[float, float, float, float]
    temperatures_c: tuple[tuple[str, float], ...]


# --- maps and plans -------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class OccupancyGrid(_ArrayRecord):
    """`/traversability` and `/traversability/certainty` (nav_msgs/OccupancyGrid).

    `cells` is int8 (height, width): -1 unknown, 0..100 cost or certainty.
    Row 0 is at the origin (the grid's y = 0 edge) and column 0 at x = 0, as the
    message's row-major data; cell (r, c) covers origin + ((c, r) + [0, 1)) *
    resolution_m in the origin's frame. The message stores resolution as float32."""

    t_ns: int
    frame_id: str
    resolution_m: float
    origin_position_m: Vec3
    origin_quat_wxyz: Quat
    cells: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "cells", _readonly(self.cells))


@dataclass(frozen=True)
class Path:
    """`/plan` (nav_msgs/Path), for viewers."""

    t_ns: int
    frame_id: str
    poses: tuple[PoseStamped, ...]


@dataclass(frozen=True)
class PlanWaypoint:
    """One scheduled waypoint: at time t_ns at (x_m, y_m) in the plan's frame;
    `energy_wh` is the battery energy the plan predicts there."""

    t_ns: int
    x_m: float
    y_m: float
    speed_mps: float
    energy_wh: float
    action: str  # action: "drive" | "charge" | "wait"


@dataclass(frozen=True)
class PlanWaypoints:
    """`/plan/waypoints` (sunsync_msgs/PlanWaypoints)."""

    t_ns: int
    frame_id: str
    waypoints: tuple[PlanWaypoint, ...]


@dataclass(frozen=True)
class ExecutiveStatus:
    """`/executive/status` (sunsync_msgs/ExecutiveStatus); slack < 0 means behind."""

    t_ns: int
    goal_index: int
    schedule_slack_s: float
    energy_margin_wh: float
    replans: int


# --- safety, operator, modes, health ----------------------------------------------------


@dataclass(frozen=True)
class BumperEvent:
    """`/bumper` (sunsync_msgs/BumperEvent): the laser virtual bumper's nearest
    obstacle inside the stopping envelope (None, None when there is none) and
    its stop flag. Bearing is counter-clockwise from x of `frame_id`."""

    t_ns: int
    frame_id: str
    stop: bool
    nearest_range_m: float | None
    nearest_bearing_rad: float | None


@dataclass(frozen=True)
class TeleopArc:
    """A teleoperation arc: forward speed and yaw rate (= speed / radius)."""

    speed_mps: float
    yaw_rate_radps: float


@dataclass(frozen=True)
class OperatorCommand:
    """`/operator/command` (sunsync_msgs/OperatorCommand): a mode request, a
    teleoperation arc, wheel speeds (WHEEL_ORDER), or any combination; None
    where the operator sent nothing."""

    t_ns: int
    requested_mode: AutonomyMode | None = None
    arc: TeleopArc | None = None
    wheel_speeds_radps: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class AutonomyModeState:
    """`/autonomy/mode`: std_msgs/String carrying the enum's NAME; bag stamp = t_ns."""

    t_ns: int
    mode: AutonomyMode


@dataclass(frozen=True)
class LinkState:
    """`/link`: comm link to base up or down (std_msgs/Bool); bag stamp = t_ns."""

    t_ns: int
    up: bool


@dataclass(frozen=True)
class DiagnosticStatus:
    """One process's status; `level` is a DiagnosticLevel value (0 OK .. 3 STALE);
    `values` are (key, value) string pairs (e.g. ("stereo_valid_fraction", "0.83"))."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Diagnostics:
    """`/diagnostics` (diagnostic_msgs/DiagnosticArray)."""

    t_ns: int
    statuses: tuple[DiagnosticStatus, ...]


# --- simulation truth ---------------------------------------------------------------------


@dataclass(frozen=True)
class Rock:
    """A rock as a vertical cylinder: `position_m` is the cylinder's centre."""

    rock_id: int
    position_m: Vec3
    diameter_m: float
    height_m: float


@dataclass(frozen=True)
class RockList:
    """`/ground_truth/rocks` (visualization_msgs/MarkerArray: a DELETEALL marker
    carrying the stamp and frame, then one CYLINDER marker per rock)."""

    t_ns: int
    frame_id: str
    rocks: tuple[Rock, ...]


@dataclass(frozen=True)
class Contact:
    """`/ground_truth/collisions` (sunsync_msgs/Contact): a contact that counts as a
    collision. `normal` is a unit vector from body_b to body_a in `frame_id`."""

    t_ns: int
    frame_id: str
    body_a: str
    body_b: str
    position_m: Vec3
    normal: Vec3
    normal_force_n: float
    penetration_m: float


#: Every record type that is a topic's message in the contract.
TOPIC_RECORD_TYPES: tuple[type, ...] = (
    Clock,
    TfMessage,
    Image,
    CompressedImage,
    CameraInfo,
    LaserScan,
    GnssFix,
    GnssHeading,
    Tilt,
    ImuSample,
    JointStates,
    Odometry,
    CmdArc,
    BatteryState,
    PowerTelemetry,
    HardwareStatus,
    OccupancyGrid,
    Path,
    PlanWaypoints,
    ExecutiveStatus,
    BumperEvent,
    OperatorCommand,
    AutonomyModeState,
    LinkState,
    Diagnostics,
    RockList,
    Contact,
)
