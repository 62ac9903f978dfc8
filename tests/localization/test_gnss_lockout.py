"""The online fuser when its dead reckoning goes wrong beyond its covariance, and the
GNSS gate would otherwise shut good fixes out (`graph.GnssLockout`):
- a dGPS drop-out ends while the rover stands, the pose having drifted in it;
- the rover stands wedged while its wheels turn, as in issue 8's 24-hour physics run
  at 12.0 h (wheel odometry read up to 0.08 m/s for 2 minutes; the live pose drifted
  1.5 m from fixes of 3 cm)."""

import numpy as np
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix, Odometry
from sunsync.datasets.scenarios import load_scenario
from sunsync.localization.fusion import FusionConfig
from sunsync.localization.live_pose import FusedPose
from sunsync.localization.sensor_set import Extrinsic

T0 = 995_500_000_000_000_000
STEP_NS = 100_000_000  # odometry at 10 Hz, fixes at 1 Hz
SPEED_MPS = 0.3
OVER_READ = 1.03  # wheel slip in the drop-out: odometry reads 3 % long (assumed)
SIGMA_M = 0.02  # dGPS 1-sigma


def _odometry(t_ns: int, x_m: float, v_mps: float) -> Odometry:
    cov = tuple(np.diag([1e-4] * 6).ravel())
    return Odometry(
        t_ns, "odom", "base_link", (x_m, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (v_mps, 0.0, 0.0),
        (0.0, 0.0, 0.0), cov, cov,
    )  # fmt: skip


def _fix(frame: EnuFrame, t_ns: int, east_m: float) -> GnssFix:
    lat, lon, alt = (float(np.ravel(v)[0]) for v in frame.to_geodetic(np.array([east_m, 0, 0])))
    var = SIGMA_M**2
    return GnssFix(t_ns, "gnss", lat, lon, alt, (var, 0, 0, 0, var, 0, 0, 0, 6.25 * var))


def test_fixes_after_a_drop_out_pull_a_parked_pose_back() -> None:
    site = load_scenario("devon-2001").site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    pose = FusedPose(frame, {"gnss": Extrinsic((0.0, 0.0, 0.0))})
    heartbeat_s = FusionConfig().heartbeat_s
    drive_s, dropout_s = 97.0, 30.0  # the drop-out is the drive's last 30 s
    true_m = odo_m = 0.0
    errors: dict[float, float] = {}
    end_s = drive_s + 2 * heartbeat_s + 10.0
    for i in range(round(end_s * 10)):
        t_s = i / 10
        t_ns = T0 + i * STEP_NS
        moving = t_s < drive_s
        in_dropout = drive_s - dropout_s <= t_s < drive_s
        v = SPEED_MPS if moving else 0.0
        true_m += v * 0.1
        odo_m += v * 0.1 * (OVER_READ if in_dropout else 1.0)
        pose.add(_odometry(t_ns, odo_m, v * (OVER_READ if in_dropout else 1.0)))
        if i % 10 == 0 and not in_dropout:
            pose.add(_fix(frame, t_ns, true_m))
        got = pose.current()
        if got is not None:
            errors[t_s] = float(got[1][0, 3]) - true_m
    # the drop-out left the pose ~27 cm long (3 % of 9 m)
    assert errors[drive_s + 1.0] > 0.2
    # within two heartbeats of standing, the second fix the gate rejects has re-anchored
    # the pose on the fixes, 2 cm
    assert abs(errors[end_s - 0.1]) < 0.05


WEDGED_READ_MPS = 0.08  # what the spinning wheels read while the rover stands


def test_a_wedged_rover_whose_wheels_turn_keeps_to_its_fixes() -> None:
    site = load_scenario("devon-2001").site
    frame = EnuFrame(site.body, site.latitude_deg, site.longitude_deg, site.elevation_m)
    pose = FusedPose(frame, {"gnss": Extrinsic((0.0, 0.0, 0.0))})
    drive_s, wedged_s = 60.0, 60.0
    true_m = odo_m = 0.0
    errors: dict[float, float] = {}
    for i in range(round((drive_s + wedged_s) * 10)):
        t_s = i / 10
        t_ns = T0 + i * STEP_NS
        wedged = t_s >= drive_s
        true_m += 0.0 if wedged else SPEED_MPS * 0.1
        read = WEDGED_READ_MPS if wedged else SPEED_MPS
        odo_m += read * 0.1
        pose.add(_odometry(t_ns, odo_m, read))
        if i % 10 == 0:
            pose.add(_fix(frame, t_ns, true_m))
        got = pose.current()
        if got is not None:
            errors[t_s] = float(got[1][0, 3]) - true_m
    wedged_errors = np.abs([e for t, e in errors.items() if t >= drive_s])
    # the odometry alone would be 4.8 m out by the end; the gate rejects the first fix
    # or two that disagree, then the lockout re-anchors the pose on the next: it keeps
    # within about three fix periods of false motion (0.24 m) of the fixes, 2 cm
    # (before the lockout, the gate's 10 s reset took one Huber-weighted fix at a time
    # and the pose ran 4.6 m out here)
    assert wedged_errors.max() < 3 * WEDGED_READ_MPS + 4 * SIGMA_M
    assert np.sqrt(np.mean(wedged_errors**2)) < 0.15
