"""The stream-level fusion contract: which sensor streams a bag (or the
simulator) provides, how each is used, and where each sensor sits on the rover.

`fuse(SensorSet, FusionConfig) -> FusedTrajectory` is the one entry point for a
recorded bag; `sunsync bags process` builds a SensorSet from a topic map.

World frame of the result (`frame_id` "odom"; the issue's `final_position_m` is
`FusedTrajectory.final_position_m`): the origin is the first fused position; the
axes are those of the absolute orientation sensor when one is fused (the IMU's
orientation, whose yaw is ENU per REP-103, or the GNSS heading, ENU), else GNSS
positions fix ENU axes, else those of the first pose, as robot_localization's
`odom` frame (its yaw; roll and pitch levelled when a tilt sensor or an IMU is
fused). With GNSS, `FusedTrajectory.origin_enu_m` is that origin in the ENU frame
of `enu_frame`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, ImuSample, Odometry, Tilt
from sunsync.localization.fusion import FusedTrajectory, FusionConfig

#: Fields of a bag's nav_msgs/Odometry that fusion can use.
ODOMETRY_USES = frozenset({"pose", "twist"})
#: Fields of a bag's sensor_msgs/Imu that fusion can use.
IMU_USES = frozenset({"orientation", "angular_velocity", "linear_acceleration"})
#: Keys of `SensorSet.extrinsics`.
SENSOR_KEYS = frozenset({"imu", "odometry", "gnss", "heading", "tilt"})


@dataclass(frozen=True)
class Extrinsic:
    """A sensor's pose in base_link (maps sensor coordinates into base_link)."""

    xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SensorSet:
    """Time-ordered sensor streams and how to use them.

    `odometry_use` is {"twist"} (body velocities, integrated between keyframes)
    or {"pose", "twist"} (pose deltas between keyframes); `imu_use` is any subset
    of IMU_USES ("angular_velocity" and "linear_acceleration" together switch on
    IMU preintegration, "orientation" an absolute attitude factor). A sensor
    missing from `extrinsics` sits at base_link. `enu_frame` is the ENU origin
    for GNSS fixes; None puts it at the first fix. `visual_odometry` holds base_link
    poses (in its own first frame) from stereo VO: their deltas between keyframes
    join the wheel odometry (GPS-denied mode)."""

    odometry: Sequence[Odometry] = ()
    odometry_use: frozenset[str] = frozenset({"twist"})
    imu: Sequence[ImuSample] = ()
    imu_use: frozenset[str] = frozenset()
    gnss: Sequence[GnssFix] = ()
    heading: Sequence[GnssHeading] = ()
    tilt: Sequence[Tilt] = ()
    extrinsics: Mapping[str, Extrinsic] = field(default_factory=dict)
    enu_frame: EnuFrame | None = None
    visual_odometry: Sequence[Odometry] = ()  # base_link poses from stereo_vo.vo_odometry


def fuse(
    sensors: SensorSet,
    config: FusionConfig = FusionConfig(),  # noqa: B008 - frozen, hence safe to share
    covariance_t_ns: Sequence[int] | None = None,
) -> FusedTrajectory:
    """Batch-fuse a sensor set (Levenberg-Marquardt over Pose3 keyframes; see
    `batch`). Covariances at the keyframes nearest `covariance_t_ns` (None: all).
    Raises FusionError when there is too little data to fuse."""
    # deferred: the factor modules import this module's dataclasses
    from sunsync.localization.batch import fuse_streams
    from sunsync.localization.streams import Streams

    return fuse_streams(Streams.of(sensors), config, covariance_t_ns)
