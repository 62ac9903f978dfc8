"""Sensor records as time-sorted numpy arrays, in base_link, ready for factors.

`Streams.of(SensorSet)` converts once: each stream is sorted by stamp, rotated
and shifted into base_link by its extrinsic, and GNSS fixes go to ENU through
`datasets.geodesy.EnuFrame` (through ECEF, so correct at the poles). Every
later step (keyframes, factors, initial values) works on these arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.bodies import Body
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, ImuSample, Odometry, Tilt
from sunsync.localization.noise import covariance_diagonals
from sunsync.localization.sensor_set import Extrinsic, SensorSet

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def rotation_of(extrinsic: Extrinsic) -> Rotation:
    return Rotation.from_quat(np.asarray(extrinsic.quat_wxyz, dtype=np.float64), scalar_first=True)


def matrix_of(extrinsic: Extrinsic) -> FloatArray:
    """The extrinsic's rotation matrix (the quaternion formula: no scipy object, as this
    runs once per online keyframe)."""
    w, x, y, z = np.asarray(extrinsic.quat_wxyz, dtype=np.float64) / np.linalg.norm(
        extrinsic.quat_wxyz
    )
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class OdometryArrays:
    t_ns: IntArray
    position_m: FloatArray  # (N, 3) base_link in the odometry's frame
    quat_wxyz: FloatArray  # (N, 4)
    velocity_mps: FloatArray  # (N, 3) base_link, in base_link axes
    angular_velocity_radps: FloatArray  # (N, 3)
    twist_variance: FloatArray  # (N, 6) vx vy vz wx wy wz
    pose_variance: FloatArray  # (N, 6) x y z rx ry rz


@dataclass(frozen=True)
class ImuArrays:
    t_ns: IntArray
    quat_wxyz: FloatArray  # (N, 4) base_link in the IMU's world; NaN where not provided
    orientation_variance: FloatArray  # (N, 3)
    angular_velocity_radps: FloatArray  # (N, 3) sensor axes (preintegration takes body_P_sensor)
    angular_velocity_variance: FloatArray  # (N, 3)
    linear_acceleration_mps2: FloatArray  # (N, 3) sensor axes
    linear_acceleration_variance: FloatArray  # (N, 3)


@dataclass(frozen=True)
class GnssArrays:
    t_ns: IntArray
    enu_m: FloatArray  # (N, 3) antenna in ENU of `frame`
    variance_m2: FloatArray  # (N, 3)
    frame: EnuFrame


@dataclass(frozen=True)
class HeadingArrays:
    t_ns: IntArray
    yaw_rad: FloatArray  # ENU, of the antenna baseline
    pitch_rad: FloatArray
    yaw_variance_rad2: FloatArray
    pitch_variance_rad2: FloatArray


@dataclass(frozen=True)
class TiltArrays:
    t_ns: IntArray
    roll_rad: FloatArray  # of the tilt sensor
    pitch_rad: FloatArray
    variance_rad2: FloatArray


def _order(t_ns: Sequence[int]) -> tuple[IntArray, NDArray[np.intp]]:
    t = np.asarray(t_ns, dtype=np.int64)
    order = np.argsort(t, kind="stable")
    return t[order], order


def odometry_arrays(odom: Sequence[Odometry], extrinsic: Extrinsic) -> OdometryArrays:
    """Odometry of a sensor frame turned into base_link motion: v_b = R v_s - w_b x t,
    and T_wb = T_ws T_bs^-1 for its poses (nothing to turn for a sensor at base_link)."""
    t, order = _order([o.t_ns for o in odom])
    v_b = np.array([odom[i].linear_velocity_mps for i in order], dtype=np.float64).reshape(-1, 3)
    w_b = np.array([odom[i].angular_velocity_radps for i in order], dtype=np.float64)
    w_b = w_b.reshape(-1, 3)
    pos = np.array([odom[i].position_m for i in order], dtype=np.float64).reshape(-1, 3)
    quat = np.array([odom[i].quat_wxyz for i in order], dtype=np.float64).reshape(-1, 4)
    if extrinsic != Extrinsic() and len(t):
        r_bs = rotation_of(extrinsic)
        lever = np.asarray(extrinsic.xyz_m, dtype=np.float64)
        w_b = r_bs.apply(w_b)
        v_b = r_bs.apply(v_b) - np.cross(w_b, lever)
        r_wb = Rotation.from_quat(quat, scalar_first=True) * r_bs.inv()
        pos = pos - r_wb.apply(lever)
        quat = r_wb.as_quat(scalar_first=True)
    tw = covariance_diagonals([odom[i].twist_covariance for i in order], 6)
    pv = covariance_diagonals([odom[i].pose_covariance for i in order], 6)
    return OdometryArrays(
        t,
        pos,
        quat,
        v_b,
        w_b,
        tw.reshape(-1, 6),
        pv.reshape(-1, 6),
    )


def imu_arrays(imu: Sequence[ImuSample], extrinsic: Extrinsic) -> ImuArrays:
    """Orientation is turned into base_link's (R_wb = R_ws R_bs^T); rates and
    accelerations stay in sensor axes for preintegration's body_P_sensor."""
    t, order = _order([s.t_ns for s in imu])
    quat = np.full((len(t), 4), np.nan)
    have = np.array([imu[i].quat_wxyz is not None for i in order], dtype=bool)
    ori_var = covariance_diagonals([imu[i].orientation_covariance for i in order], 3)
    have &= ori_var[:, 0] != -1.0
    if np.any(have):
        q = np.array([imu[i].quat_wxyz for i, h in zip(order, have, strict=True) if h])
        r_wb = Rotation.from_quat(q, scalar_first=True) * rotation_of(extrinsic).inv()
        quat[have] = r_wb.as_quat(scalar_first=True)

    def vec(name: str) -> FloatArray:
        return np.array([getattr(imu[i], name) for i in order], dtype=np.float64).reshape(-1, 3)

    def var(name: str) -> FloatArray:
        return covariance_diagonals([getattr(imu[i], name) for i in order], 3)

    return ImuArrays(
        t,
        quat,
        ori_var,
        vec("angular_velocity_radps"),
        var("angular_velocity_covariance"),
        vec("linear_acceleration_mps2"),
        var("linear_acceleration_covariance"),
    )


def gnss_frame(gnss: Sequence[GnssFix]) -> EnuFrame:
    """ENU at the first fix with a position (Earth, WGS84)."""
    for g in gnss:
        if g.status >= 0 and np.all(np.isfinite([g.latitude_deg, g.longitude_deg, g.altitude_m])):
            return EnuFrame(Body.EARTH, g.latitude_deg, g.longitude_deg, g.altitude_m)
    return EnuFrame(Body.EARTH, 0.0, 0.0, 0.0)


def gnss_enu(gnss: Sequence[GnssFix], to_enu: EnuFrame) -> FloatArray:
    """ENU (N, 3) of each fix, in order; NaN for a fix without a position (NaN, or
    NavSatStatus STATUS_NO_FIX = -1)."""
    lla = np.array(
        [(g.latitude_deg, g.longitude_deg, g.altitude_m) for g in gnss], dtype=np.float64
    ).reshape(-1, 3)
    status = np.array([g.status for g in gnss], dtype=np.int64)
    ok = np.all(np.isfinite(lla), axis=1) & (status >= 0)
    enu = np.full((len(gnss), 3), np.nan)
    if np.any(ok):
        enu[ok] = to_enu.to_enu(lla[ok, 0], lla[ok, 1], lla[ok, 2])
    return enu


def gnss_arrays(gnss: Sequence[GnssFix], frame: EnuFrame | None) -> GnssArrays:
    """Fixes with a position, sorted, in ENU of `frame` (None: at the first fix)."""
    t, order = _order([g.t_ns for g in gnss])
    ordered = [gnss[i] for i in order]
    frame = frame or gnss_frame(ordered)
    enu = gnss_enu(ordered, frame)
    var = gnss_variances(ordered)
    ok = np.all(np.isfinite(enu), axis=1)
    return GnssArrays(t[ok], enu[ok], var[ok], frame)


def gnss_variances(gnss: Sequence[GnssFix]) -> FloatArray:
    """Per-axis variances (N, 3); -1 ("not provided": the sensor default applies) where
    NavSatFix says COVARIANCE_TYPE_UNKNOWN (0), whatever numbers it carries."""
    var = covariance_diagonals([g.position_covariance_m2 for g in gnss], 3)
    unknown = np.array([g.covariance_type == 0 for g in gnss], dtype=bool)
    var[unknown] = -1.0
    return var


def heading_arrays(heading: Sequence[GnssHeading]) -> HeadingArrays:
    t, order = _order([h.t_ns for h in heading])
    rows = np.array(
        [
            (
                heading[i].yaw_rad,
                heading[i].pitch_rad,
                heading[i].yaw_variance_rad2,
                heading[i].pitch_variance_rad2,
            )
            for i in order
        ],
        dtype=np.float64,
    ).reshape(-1, 4)
    return HeadingArrays(t, rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3])


def tilt_arrays(tilt: Sequence[Tilt]) -> TiltArrays:
    t, order = _order([s.t_ns for s in tilt])
    rows = np.array(
        [(tilt[i].roll_rad, tilt[i].pitch_rad, tilt[i].variance_rad2) for i in order],
        dtype=np.float64,
    ).reshape(-1, 3)
    return TiltArrays(t, rows[:, 0], rows[:, 1], rows[:, 2])


@dataclass(frozen=True)
class Streams:
    """A SensorSet as arrays, with the uses resolved to flags."""

    odometry: OdometryArrays
    odometry_pose: bool  # pose deltas (else twist integration)
    imu: ImuArrays
    imu_orientation: bool
    imu_gyro: bool
    imu_preintegration: bool  # gyro and accelerometer both used
    gnss: GnssArrays
    heading: HeadingArrays
    tilt: TiltArrays
    extrinsics: dict[str, Extrinsic]
    visual: OdometryArrays  # stereo VO poses of base_link

    @classmethod
    def of(cls, sensors: SensorSet) -> Streams:
        ext = {key: sensors.extrinsics.get(key, Extrinsic()) for key in _KEYS}
        imu = imu_arrays(sensors.imu, ext["imu"])
        use = sensors.imu_use
        has_imu = len(imu.t_ns) > 0
        return cls(
            odometry_arrays(sensors.odometry, ext["odometry"]),
            "pose" in sensors.odometry_use,
            imu,
            has_imu and "orientation" in use and bool(np.any(np.isfinite(imu.quat_wxyz[:, 0]))),
            has_imu and "angular_velocity" in use,
            has_imu and {"angular_velocity", "linear_acceleration"} <= use,
            gnss_arrays(sensors.gnss, sensors.enu_frame),
            heading_arrays(sensors.heading),
            tilt_arrays(sensors.tilt),
            ext,
            odometry_arrays(sensors.visual_odometry, Extrinsic()),
        )


_KEYS = ("imu", "odometry", "gnss", "heading", "tilt")


def nearest_within(
    sorted_t_ns: IntArray, query_ns: IntArray, tolerance_ns: int
) -> NDArray[np.intp]:
    """Index of the nearest stamp in `sorted_t_ns` for each query, -1 when none is within
    `tolerance_ns`."""
    if len(sorted_t_ns) == 0:
        return np.full(len(query_ns), -1, dtype=np.intp)
    hi = np.clip(np.searchsorted(sorted_t_ns, query_ns), 1, max(len(sorted_t_ns) - 1, 1))
    lo = np.maximum(hi - 1, 0)
    hi = np.minimum(hi, len(sorted_t_ns) - 1)
    pick = np.where(
        np.abs(sorted_t_ns[lo] - query_ns) <= np.abs(sorted_t_ns[hi] - query_ns), lo, hi
    )
    return np.where(np.abs(sorted_t_ns[pick] - query_ns) <= tolerance_ns, pick, -1).astype(np.intp)
