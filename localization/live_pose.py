"""The pose the closed loop navigates by: the GTSAM fixed-lag fuser's latest keyframe
(`localization.online.OnlineFuser` over LIVE_LAG_S: wheel odometry with the gyro's
rates, dGPS fixes, dual-antenna heading and tilt), carried forward to the present by the
wheel odometry since that keyframe.

The motion between keyframes is the wheels' speed turned by the gyro (LIVE_IMU_USE), its
bias taken out as measured while the rover stands (`gyro_bias.GyroBias`). Replayed over
session 13's 24-hour physics bag (`benchmarks/live_pose_ate.py`): with the wheels' own
heading a 72 s dGPS drop-out (which takes the dual-antenna heading too) left the pose
1.16 m off; with the gyro the hour's ATE went from 9.7 to 4.4 cm, the whole bag's from
6.0 to 4.9 cm, and the poses more than 0.3 m off from 108 to 25. The gyro only: IMU
preintegration (the accelerometer too, its bias in the graph) jumped by up to 1.25 m
every 120 s in the same replay, as gtsam's fixed-lag smoother marginalized the IMU chain
(borglab/gtsam #1638).

Table 3, step 1 reads the robot's pose "from the state estimator"; a keyframe is
decided only once records a little newer than it have arrived, so the latest one
lags the present by up to a keyframe period (0.5 s). The odometry delta between the
keyframe and now, a planar motion in base_link over well under a metre, closes that
gap (roll and pitch are held at the keyframe's). Never ground truth.

The fuser's first keyframe is the first odometry stamp it has; it is anchored to a
dGPS fix only if one lies within `gnss_association_s` of it, and an unanchored first
keyframe sits at the ENU origin (position prior of 10 m), which then gates every fix
when the drive starts far from the origin. So nothing reaches the fuser before the
first valid fix, and odometry from that fix's stamp on (fixes and joint states share
whole-period stamps).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, ImuSample, Odometry, Tilt
from sunsync.localization.gyro_bias import GyroBias
from sunsync.localization.online import OnlineEstimate, OnlineFuser
from sunsync.localization.sensor_set import Extrinsic

FloatArray = NDArray[np.float64]
# The fuser smooths this much of the newest keyframes and marginalizes the rest, so that
# a navigation cycle costs the same late in a mission as early (`OnlineFuser`; assumed:
# two of the parked keyframe heartbeats, 60 s, and 240 keyframes while driving)
LIVE_LAG_S = 120.0
# The IMU's share of the live pose: its rates turn the odometry (the module docstring)
LIVE_IMU_USE = frozenset({"angular_velocity"})
# Wheel odometry slower than this in speed and turn rate counts as standing still, for
# the gyro's bias: encoders that moved less than a millimetre a second
STANDING_MPS, STANDING_RADPS = 1e-3, 1e-3
# IMU samples kept while no odometry covers them: 2 minutes at 50 Hz, more than a
# parked step's (60 s, whose samples come before its joint states); without odometry
# the fuser has no keyframe to put them in
PENDING_IMU_MAX = 6000


def planar_delta(from_xy_yaw: FloatArray, to_xy_yaw: FloatArray) -> tuple[float, float, float]:
    """(dx, dy, dyaw) of `to` in the frame of `from` (both (x, y, yaw) in odom)."""
    c, s = math.cos(from_xy_yaw[2]), math.sin(from_xy_yaw[2])
    dx, dy = to_xy_yaw[0] - from_xy_yaw[0], to_xy_yaw[1] - from_xy_yaw[1]
    return c * dx + s * dy, -s * dx + c * dy, float(to_xy_yaw[2] - from_xy_yaw[2])


def compose_planar(T_map_base: FloatArray, dx_m: float, dy_m: float, dyaw_rad: float) -> FloatArray:
    """T_map_base followed by a planar motion (dx, dy, dyaw) in base_link."""
    step = np.eye(4)
    c, s = math.cos(dyaw_rad), math.sin(dyaw_rad)
    step[:2, :2] = [[c, -s], [s, c]]
    step[:2, 3] = dx_m, dy_m
    return np.asarray(T_map_base @ step)


def estimate_matrix(est: OnlineEstimate) -> FloatArray:
    """The fused keyframe as a 4 x 4 T_map_base."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(est.quat_wxyz, scalar_first=True).as_matrix()
    T[:3, 3] = est.position_m
    return T


class FusedPose:
    """Feeds the fuser and answers T_map_base at the latest odometry stamp (`lag_s`
    None: the full smoother, for comparison)."""

    def __init__(
        self,
        frame: EnuFrame,
        extrinsics: Mapping[str, Extrinsic] | None = None,
        lag_s: float | None = LIVE_LAG_S,
    ) -> None:
        self.fuser = OnlineFuser(
            enu_frame=frame, extrinsics=extrinsics, lag_s=lag_s, imu_use=LIVE_IMU_USE
        )
        self.gyro_bias = GyroBias()
        self._odom_t_ns: list[int] = []
        self._odom_xy_yaw: list[tuple[float, float, float]] = []
        self._imu_pending: list[ImuSample] = []
        self._first_fix_ns: int | None = None

    def add(self, record: object) -> None:
        """One sensor record; the types the fuser does not use are ignored, and fixes
        without a solution (status < 0, NaN) are left out. An IMU sample waits for the
        odometry record whose interval holds its stamp (records may come grouped by
        sensor), which says whether the rover stood then; it reaches the fuser with the
        gyro's bias removed, before that odometry."""
        if isinstance(record, ImuSample):
            self._imu_pending.append(record)
            del self._imu_pending[:-PENDING_IMU_MAX]
            return
        if isinstance(record, GnssFix):
            if record.status < 0 or not math.isfinite(record.latitude_deg):
                return
            if self._first_fix_ns is None:
                self._first_fix_ns = record.t_ns
        if isinstance(record, Odometry):
            self._release_imu(record)
            self._remember(record)
        if self._first_fix_ns is None or record.t_ns < self._first_fix_ns:  # type: ignore[attr-defined]
            return
        if isinstance(record, (Odometry, GnssFix, GnssHeading, Tilt)):
            self.fuser.add(record)

    def _release_imu(self, odom: Odometry) -> None:
        """The IMU samples up to `odom`'s stamp, to the gyro's bias (if the wheels stood
        over the interval `odom` measures) and then to the fuser."""
        standing = (
            math.hypot(*odom.linear_velocity_mps) < STANDING_MPS
            and math.hypot(*odom.angular_velocity_radps) < STANDING_RADPS
        )
        pending = sorted(self._imu_pending, key=lambda r: r.t_ns)
        n = int(np.searchsorted([r.t_ns for r in pending], odom.t_ns, side="right"))
        for imu in pending[:n]:
            if standing:
                self.gyro_bias.at_rest(imu.angular_velocity_radps)
            if self._first_fix_ns is not None and imu.t_ns >= self._first_fix_ns:
                w = np.asarray(imu.angular_velocity_radps) - self.gyro_bias.bias_radps
                self.fuser.add(replace(imu, angular_velocity_radps=(w[0], w[1], w[2])))
        self._imu_pending = pending[n:]

    def _remember(self, odom: Odometry) -> None:
        qw, _, _, qz = odom.quat_wxyz
        yaw = 2.0 * math.atan2(qz, qw)  # WheelOdometry's planar quaternion
        self._odom_t_ns.append(odom.t_ns)
        self._odom_xy_yaw.append((odom.position_m[0], odom.position_m[1], yaw))

    def current(self) -> tuple[int, FloatArray] | None:
        """(stamp, T_map_base) now: the fused keyframe advanced by odometry; None before
        the fuser's first keyframe."""
        est = self.fuser.update()
        if est is None or not self._odom_t_ns:
            return None
        stamps = np.asarray(self._odom_t_ns, dtype=np.int64)
        k = max(int(np.searchsorted(stamps, est.t_ns, side="right")) - 1, 0)
        then = np.asarray(self._odom_xy_yaw[k])
        now = np.asarray(self._odom_xy_yaw[-1])
        T = compose_planar(estimate_matrix(est), *planar_delta(then, now))
        # keep the history from the keyframe on (the next keyframe is later)
        del self._odom_t_ns[:k], self._odom_xy_yaw[:k]
        return int(stamps[-1]), T


def yaw_of(T: FloatArray) -> float:
    """Heading (ZYX yaw) of a 4 x 4 pose."""
    return float(math.atan2(T[1, 0], T[0, 0]))
