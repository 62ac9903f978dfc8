"""The closed loop's pose over a ditch: the physics rover's wheel odometry
(`sunsync.sim_drive.WheelOdometry`) and its fusion (`localization.live_pose.FusedPose`)
must follow a quick change of pitch and the climb that goes with it.

Wheels measure no z, roll or pitch rate. When the odometry's twist covariance said those
were zero, the fused pitch lagged the tilt sensor by a minute and z went 1.4 m wrong in
the session 10 physics run, over a ditch where the true pitch swung from +8 to -8 deg in
ten seconds."""

import math

import numpy as np
from scipy.spatial.transform import Rotation
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, GnssHeading, JointStates, Tilt
from sunsync.datasets.scenarios import load_scenario
from sunsync.localization.live_pose import FusedPose
from sunsync.localization.sensor_set import Extrinsic

from sunsync.sim_drive import GNSS_ANTENNA_M, WheelOdometry

T0 = 995_500_000_000_000_000
STEP_S = 0.2  # joint states at 5 Hz, as devon-2001's odometry; fixes and tilt at 1 Hz
SPEED_MPS = 0.3
SLOPE_RAD = math.radians(8.0)  # 4 m down at 8 deg, 4 m up, as the session 10 ditch
SIGMA_M, SIGMA_RAD = 0.03, math.radians(0.2)  # devon-2001's dGPS and tilt sensor


def _ground(s_m: float) -> tuple[float, float, float]:
    """(x, z, pitch) after s_m along the surface: 5 m flat, the ditch, flat again.
    Pitch is ZYX (positive nose down)."""
    legs = [(5.0, 0.0), (4.0, SLOPE_RAD), (4.0, -SLOPE_RAD), (math.inf, 0.0)]
    x = z = 0.0
    for length, down in legs:
        d = min(s_m, length)
        x, z = x + d * math.cos(down), z - d * math.sin(down)
        s_m -= d
        if s_m <= 0.0:
            return x, z, down
    raise AssertionError


def test_the_fused_pose_follows_a_ditch() -> None:
    scenario = load_scenario("devon-2001")
    geom, site = scenario.rover.geometry, scenario.site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    rng = np.random.default_rng(11)
    odometry = WheelOdometry(geom)
    pose = FusedPose(frame, {"gnss": Extrinsic(GNSS_ANTENNA_M)})
    names = ("front_left_wheel", "front_right_wheel", "rear_left_wheel", "rear_right_wheel")
    errors = []
    for i in range(round(60.0 / STEP_S)):
        t_ns = T0 + round(i * STEP_S * 1e9)
        s_m = SPEED_MPS * i * STEP_S
        wheel_rad = s_m / geom.wheel_radius_m
        js = JointStates(t_ns, (*names, "axle_yaw"), (wheel_rad,) * 4 + (0.0,), (), ())
        odom = odometry.update(js)
        if odom is not None:
            pose.add(odom)
        x, z, pitch = _ground(s_m)
        if i % round(1.0 / STEP_S) == 0:
            R = Rotation.from_euler("ZYX", [0.0, pitch, 0.0])
            antenna = np.array([x, 0.0, z]) + R.apply(GNSS_ANTENNA_M) + rng.normal(0, SIGMA_M, 3)
            lat, lon, alt = (float(np.ravel(v)[0]) for v in frame.to_geodetic(antenna))
            var = SIGMA_M**2
            pose.add(GnssFix(t_ns, "gnss", lat, lon, alt, (var, 0, 0, 0, var, 0, 0, 0, var)))
            noisy_pitch = pitch + rng.normal(0, SIGMA_RAD)
            pose.add(GnssHeading(t_ns, "gnss", 0.0, noisy_pitch, SIGMA_RAD**2, SIGMA_RAD**2))
            pose.add(Tilt(t_ns, "tilt", rng.normal(0, SIGMA_RAD), noisy_pitch, SIGMA_RAD**2))
        got = pose.current()
        if got is not None and i % round(1.0 / STEP_S) == 0:
            T = got[1]
            est_pitch = -math.asin(T[2, 0])
            errors.append((s_m, T[2, 3] - z, math.degrees(est_pitch - pitch)))
    err = np.array(errors)
    # 1 s after each change of slope (the fused pose answers for the latest keyframe,
    # up to a keyframe period behind, and the slope changes under the rover in between)
    settled = ~np.any(np.abs(err[:, :1] - [[5.0, 9.0, 13.0]]) < 1.1 * SPEED_MPS, axis=1)
    settled &= err[:, 0] > 1.0  # from the first fix on
    # pitch within 1.5 deg (the sensors' 0.2 deg plus a keyframe's lag of change), z
    # within 10 cm (3 cm fixes; the old fusion was 0.5 m off by the ditch's bottom)
    assert np.max(np.abs(err[settled, 2])) < 1.5, err[settled]
    assert np.max(np.abs(err[settled, 1])) < 0.10, err[settled]
