"""The pieces under fusion, each against a slow obvious reference: segment twist
integration, keyframe selection, covariance floors, wheel ticks to odometry."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sunsync.datasets.records import GnssFix, JointStates
from sunsync.datasets.rover import RoverGeometry, robot_curvature_1pm, wheel_speeds_radps
from sunsync.localization.keyframes import select_keyframes_all
from sunsync.localization.motion import integrate_segments, pieces
from sunsync.localization.noise import covariance_diagonals, mahalanobis2, safe_sigmas
from sunsync.localization.streams import gnss_variances
from sunsync.localization.wheel_odometry import odometry_from_joint_states


def _slow_integrate(t_ns, v, w, a, b):  # type: ignore[no-untyped-def]
    """Reference: 1000 sub-steps per piece with scipy rotations."""
    r = Rotation.identity()
    p = np.zeros(3)
    for i in range(len(t_ns)):
        start = max(t_ns[i], a)
        end = b if i + 1 == len(t_ns) else min(t_ns[i + 1], b)
        if end <= start:
            continue
        h = (end - start) / 1e9 / 1000
        for _ in range(1000):
            p = p + r.apply(v[i]) * h
            r = r * Rotation.from_rotvec(w[i] * h)
    return r.as_matrix(), p


def test_segment_integration_matches_fine_reference() -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.integers(40_000_000, 60_000_000, 12)).astype(np.int64)
    v = rng.normal(0.0, 0.5, (12, 3))
    w = rng.normal(0.0, 0.4, (12, 3))
    var = np.abs(rng.normal(0.0, 1e-3, (12, 6)))
    keys = np.array([t[1] + 7_000_000, t[5], t[9] - 3_000_000], dtype=np.int64)
    rots, trans, dist, var_dt2, _ = integrate_segments(t, v, w, var, keys)
    for j in range(2):
        r_ref, p_ref = _slow_integrate(t, v, w, keys[j], keys[j + 1])
        # mid-rotation chords are second order: ~1e-5 m over 0.2 m pieces
        assert np.allclose(trans[j], p_ref, atol=1e-4)
        assert np.allclose(rots[j], r_ref, atol=1e-6)
        idx, dt = pieces(t, int(keys[j]), int(keys[j + 1]))
        assert dist[j] == pytest.approx(float(np.sum(np.linalg.norm(v[idx], axis=1) * dt)))
        assert np.allclose(var_dt2[j], np.sum(var[idx] * dt[:, None] ** 2, axis=0))


def test_keyframes_2hz_moving_heartbeat_parked() -> None:
    t = (np.arange(0, 20 * 600) * 50_000_000).astype(np.int64)  # 20 Hz for 600 s
    speed = np.where((t > 200e9) & (t < 500e9), 0.0, 0.3)
    keys = select_keyframes_all(
        t, speed, np.ones(len(t), dtype=bool), 0.02, 500_000_000, 60_000_000_000
    )
    dt = np.diff(t[keys]) / 1e9
    # 300 s moving at 2 Hz, 300 s parked at one per 60 s
    assert 595 <= len(keys) <= 610
    assert np.median(dt) == pytest.approx(0.5)
    assert dt.max() == pytest.approx(
        60.0, rel=0.011
    )  # a keyframe may come 1 % early (jitter slack)
    assert keys[0] == 0 and keys[-1] == len(t) - 1


def test_safe_sigmas_floor_default_and_cap() -> None:
    s = safe_sigmas([0.0, -1.0, np.nan, 4.0, 1e12], 0.01, 5.0, unknown_sigma=1e3)
    assert np.allclose(s, [0.01, 5.0, 5.0, 2.0, 1e3])
    d = covariance_diagonals([(1, 0, 0, 0, 2, 0, 0, 0, 3), (-1,) + (0,) * 8], 3)
    assert np.allclose(d, [[1, 2, 3], [-1, -1, -1]])


def test_ticks_and_axle_angle_give_the_arc_driven() -> None:
    """On an arc at the axle angle's curvature, wheel positions from Fig. 7 speeds must
    come back as the commanded speed and yaw rate v * curvature."""
    geom = RoverGeometry(1.0, 1.6, 0.3, 0.6, np.radians(21))
    theta = 0.198  # Table 4: a 10 m arc
    speed = 0.3
    w = wheel_speeds_radps(np.array(speed), np.array(theta), np.array(theta), geom)
    t = (np.arange(0, 50) * 100_000_000).astype(np.int64)
    names = (
        "front_left_wheel",
        "front_right_wheel",
        "rear_left_wheel",
        "rear_right_wheel",
        "axle_yaw",
    )
    ticks_per_rad = 4096 / (2 * np.pi)
    states = [
        JointStates(
            int(tk),
            names,
            (*(np.floor(w * tk / 1e9 * ticks_per_rad) / ticks_per_rad), theta),
            (),
            (),
        )
        for tk in t
    ]
    odom = odometry_from_joint_states(states, geom)
    vx = np.array([o.linear_velocity_mps[0] for o in odom])
    wz = np.array([o.angular_velocity_radps[2] for o in odom])
    # base_link moves as the rear axle's centre: R_back / R_robot of the robot speed
    rear_ratio = np.cos(theta) / np.sqrt(np.cos(theta) ** 2 + np.sin(theta) ** 2 / 4)
    # tick quantisation: 1/4096 rev in 0.1 s is 4.6 mm/s at 0.3 m radius, averaged out
    assert np.mean(vx) == pytest.approx(speed * rear_ratio, abs=1e-3)
    assert np.mean(wz) == pytest.approx(speed * float(robot_curvature_1pm(theta, 1.0)), abs=1e-3)


def test_mahalanobis_3x3_matches_a_solve() -> None:
    rng = np.random.default_rng(4)
    for _ in range(20):
        a = rng.normal(size=(3, 3))
        cov = a @ a.T + 0.01 * np.eye(3)
        r = rng.normal(size=3)
        assert mahalanobis2(r, cov) == pytest.approx(float(r @ np.linalg.solve(cov, r)), rel=1e-9)


def test_unknown_gnss_covariance_type_takes_the_default() -> None:
    """NavSatFix COVARIANCE_TYPE_UNKNOWN (0) with zeros (the Xsens of tilt_laser.bag)
    means 'not provided', not 'perfect'; a known zero is floored instead."""
    zero = (0.0,) * 9
    fixes = [
        GnssFix(1, "gps", 47.0, 8.5, 400.0, zero, 0),
        GnssFix(2, "gps", 47.0, 8.5, 400.0, zero, 3),
    ]
    var = gnss_variances(fixes)
    assert np.all(var[0] == -1.0) and np.all(var[1] == 0.0)
    assert np.allclose(safe_sigmas(var, 0.01, 5.0), [[5.0] * 3, [0.01] * 3])
