"""The live pose turns with the gyro, its bias measured while the rover stands
(`localization.live_pose`, `localization.gyro_bias`): through a dGPS drop-out, which
takes the dual-antenna heading too, the wheels' heading error must not bend the track."""

import math
from dataclasses import replace

import numpy as np
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, ImuSample, Odometry
from sunsync.datasets.scenarios import load_scenario
from sunsync.localization.gyro_bias import MIN_SAMPLES, GyroBias
from sunsync.localization.live_pose import FusedPose
from sunsync.localization.sensor_set import Extrinsic

T0 = 995_500_000_000_000_000
ODOM_HZ, IMU_HZ = 5, 50  # devon-2001's odometry and IMU
SPEED_MPS = 0.3
SIGMA_M = 0.02  # dGPS 1-sigma
HEADING_SIGMA_RAD = math.radians(0.1)
# the wheels' yaw rate reads this much off while driving: the passive axle's swings
# (issue 8's 24 h run: the wheels' heading wandered 4 deg in 12 s; a steady 0.1 deg/s
# bends a 60 s drop-out's track by about 0.9 m)
WHEEL_YAW_ERROR_RADPS = math.radians(0.1)
GYRO_BIAS_RADPS = np.radians([0.06, -0.07, 0.05])  # devon-2001: 0.05 deg/s 1-sigma
GYRO_NOISE_RADPS = math.radians(0.1)  # per sample, devon-2001's


def _frame() -> EnuFrame:
    site = load_scenario("devon-2001").site
    return EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)


def _odometry(t_ns: int, xy_m: tuple[float, float], yaw_rad: float, v: float, w: float) -> Odometry:
    cov = tuple(np.diag([1e-4] * 6).ravel())
    q = (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))
    return Odometry(
        t_ns, "odom", "base_link", (*xy_m, 0.0), q, (v, 0.0, 0.0), (0.0, 0.0, w), cov, cov
    )


def _imu(t_ns: int, rng: np.random.Generator) -> ImuSample:
    w = GYRO_BIAS_RADPS + GYRO_NOISE_RADPS * rng.standard_normal(3)  # truth: no turn
    var = (
        GYRO_NOISE_RADPS**2,
        0.0,
        0.0,
        0.0,
        GYRO_NOISE_RADPS**2,
        0.0,
        0.0,
        0.0,
        GYRO_NOISE_RADPS**2,
    )
    no_orientation = (-1.0,) + (0.0,) * 8
    return ImuSample(t_ns, "base_link", None, no_orientation, tuple(w), var, (0.0, 0.0, 9.8), var)  # type: ignore[arg-type]


def _fix(frame: EnuFrame, t_ns: int, east_m: float) -> GnssFix:
    lat, lon, alt = (float(np.ravel(v)[0]) for v in frame.to_geodetic(np.array([east_m, 0, 0])))
    var = SIGMA_M**2
    return GnssFix(t_ns, "gnss", lat, lon, alt, (var, 0, 0, 0, var, 0, 0, 0, 6.25 * var))


def _north_error_after_drop_out(with_imu: bool) -> float:
    """Stand 60 s, drive east 60 s with fixes and heading, then 60 s without: the
    pose's cross-track (north) error at the drop-out's end, in metres."""
    frame = _frame()
    rng = np.random.default_rng(3)
    pose = FusedPose(frame, {"gnss": Extrinsic((0.0, 0.0, 0.0))})
    stand_s, drive_s, drop_s = 60.0, 60.0, 60.0
    true_east = 0.0
    odo_x = odo_y = odo_yaw = 0.0
    step_ns = 1_000_000_000 // IMU_HZ
    north_m = math.nan
    for i in range(round((stand_s + drive_s + drop_s) * IMU_HZ) + 1):
        t_s = i / IMU_HZ
        t_ns = T0 + i * step_ns
        moving = t_s >= stand_s
        if with_imu:
            pose.add(_imu(t_ns, rng))
        if i % (IMU_HZ // ODOM_HZ) == 0:
            dt = 1.0 / ODOM_HZ
            v = SPEED_MPS if moving else 0.0
            w = WHEEL_YAW_ERROR_RADPS if moving else 0.0
            if moving:
                true_east += v * dt
                odo_yaw += w * dt
                odo_x += v * dt * math.cos(odo_yaw)
                odo_y += v * dt * math.sin(odo_yaw)
            pose.add(_odometry(t_ns, (odo_x, odo_y), odo_yaw, v, w))
        if i % IMU_HZ == 0:
            if t_s < stand_s + drive_s:
                pose.add(_fix(frame, t_ns, true_east))
                var = HEADING_SIGMA_RAD**2
                pose.add(GnssHeading(t_ns, "gnss", 0.0, 0.0, var, var))
            got = pose.current()  # once a second (the closed loop asks at 1.5 Hz)
            if got is not None:
                north_m = float(got[1][1, 3])
    return north_m


def test_the_gyro_keeps_a_drop_outs_track_straight() -> None:
    wheels_only = _north_error_after_drop_out(with_imu=False)
    with_gyro = _north_error_after_drop_out(with_imu=True)
    # the wheels' heading turns 6 deg in the drop-out: 0.94 m north at its end
    assert wheels_only > 0.5
    # the gyro, unbiased from the standing minute to ~0.002 deg/s, turns ~0.1 deg of
    # noise over the drop-out: a few cm
    assert abs(with_gyro) < 0.1


def test_the_bias_is_the_mean_of_the_standing_readings() -> None:
    rng = np.random.default_rng(5)
    bias = GyroBias()
    readings = GYRO_BIAS_RADPS + GYRO_NOISE_RADPS * rng.standard_normal((3000, 3))  # 60 s
    for k, w in enumerate(readings):
        if k + 1 == MIN_SAMPLES - 1:
            assert not np.any(bias.bias_radps)  # too few readings yet
        bias.at_rest(tuple(w))
    # the mean of 3000 readings of 0.1 deg/s noise: 0.0018 deg/s 1-sigma; 5 sigma
    np.testing.assert_allclose(bias.bias_radps, readings.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(bias.bias_radps, GYRO_BIAS_RADPS, atol=math.radians(0.01))


def test_imu_grouped_before_its_odometry_is_sorted_by_stamp() -> None:
    """The closed loop publishes a chunk's records grouped by sensor: a parked minute's
    3000 IMU samples before its joint states, and a drive's first second likewise. Only
    the standing samples may reach the bias; the turning ones (0.2 rad/s, 50 of them)
    would move it by 0.19 deg/s."""
    rng = np.random.default_rng(7)
    pose = FusedPose(_frame(), {"gnss": Extrinsic((0.0, 0.0, 0.0))})
    imu_step, odom_step = 1_000_000_000 // IMU_HZ, 1_000_000_000 // ODOM_HZ
    standing = [_imu(T0 + i * imu_step, rng) for i in range(60 * IMU_HZ)]
    for rec in standing:
        pose.add(rec)
    for k in range(60 * ODOM_HZ + 1):
        pose.add(_odometry(T0 + k * odom_step, (0.0, 0.0), 0.0, 0.0, 0.0))
    t1 = T0 + 60 * 1_000_000_000
    for i in range(1, IMU_HZ + 1):  # the drive's first second, turning
        imu = _imu(t1 + i * imu_step, rng)
        w = imu.angular_velocity_radps
        pose.add(replace(imu, angular_velocity_radps=(w[0], w[1], w[2] + 0.2)))
    for k in range(1, ODOM_HZ + 1):
        pose.add(_odometry(t1 + k * odom_step, (0.06 * k, 0.0), 0.04 * k, SPEED_MPS, 0.2))
    mean = np.mean([r.angular_velocity_radps for r in standing], axis=0)
    # the standing samples' mean, to rounding: none of the turning ones
    np.testing.assert_allclose(pose.gyro_bias.bias_radps, mean, atol=1e-12)
