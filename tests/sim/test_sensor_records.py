"""The kinematic sensors' records, built column-wise, against the same quantities
written out sample by sample: each field comes from the right column."""

import numpy as np
import pytest
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import JointStates, Odometry, TfMessage
from sunsync.datasets.rover import body_twist
from sunsync.datasets.scenarios import load_scenario
from sunsync.sim.sensors import JOINTS, SensorModel, SensorState, TrueMotion


def _motion(n: int, rng: np.random.Generator) -> TrueMotion:
    t = 1_000_000_000_000 + np.arange(1, n + 1, dtype=np.int64) * 100_000_000  # 10 Hz
    walk = np.cumsum(rng.normal(0, 0.01, (n, 6)), axis=0)
    speed = np.abs(0.3 + walk[:, 3])
    return TrueMotion(
        t_ns=t,
        dt_s=0.1,
        x_m=np.cumsum(speed * 0.1),
        y_m=walk[:, 0],
        z_m=walk[:, 1],
        yaw_rad=walk[:, 2],
        pitch_rad=walk[:, 4] / 10,
        roll_rad=walk[:, 5] / 10,
        slope_along_rad=walk[:, 4] / 10,
        slope_across_rad=walk[:, 5] / 10,
        axle_rad=walk[:, 0] / 3,
        speed_mps=speed,
        yaw_rate_radps=rng.normal(0, 0.01, n),
        wheel_radps=np.repeat(speed[:, None] / 0.2, 4, axis=1),
    )


def test_odometry_truth_joints_and_tf_fields_per_sample() -> None:
    sc = load_scenario("devon-2001")
    frame = EnuFrame(sc.site.body, sc.site.latitude_deg, sc.site.longitude_deg, 0.0)
    m = _motion(100, np.random.default_rng(2))
    records = SensorModel(sc, frame, np.random.default_rng(7)).records(m, SensorState.start())
    odom = [r for t, r in records if t == "/wheel_odom"]
    truth = [r for t, r in records if t == "/ground_truth/odometry"]
    joints = [r for t, r in records if t == "/joint_states"]
    tf = [r for t, r in records if t == "/tf"]
    every = round(10 / sc.sensors.odometry_rate_hz)  # odometry samples among the 10 Hz steps
    assert len(odom) == len(truth) == len(joints) == len(tf) == 100 // every
    geom = sc.rover.geometry
    slip = sc.sensors.wheel_slip_sigma
    for k, (o, g, j, f) in enumerate(zip(odom, truth, joints, tf, strict=True)):
        i = (k + 1) * every - 1  # the step the sample falls on
        assert isinstance(o, Odometry) and isinstance(g, Odometry)
        assert isinstance(j, JointStates) and isinstance(f, TfMessage)
        assert o.t_ns == g.t_ns == j.t_ns == int(m.t_ns[i])
        assert (o.frame_id, o.child_frame_id, g.frame_id) == ("odom", "base_link", "map")
        assert g.position_m == (m.x_m[i], m.y_m[i], m.z_m[i])
        assert g.linear_velocity_mps == (m.speed_mps[i], 0.0, 0.0)
        assert g.angular_velocity_radps == (0.0, 0.0, m.yaw_rate_radps[i])
        # the measured twist is what the measured wheels and axle give (Fig. 7)
        vx, vy, wz = body_twist(np.array([j.velocities[:4]]), np.array([j.positions[4]]), geom)
        assert o.linear_velocity_mps == pytest.approx((vx[0], vy[0], 0.0), abs=1e-12)
        assert o.angular_velocity_radps == pytest.approx((0.0, 0.0, wz[0]), abs=1e-12)
        var = (slip * max(abs(vx[0]), 0.01)) ** 2
        expected_cov = np.diag([var, var, 1e6, 1e6, 1e6, var / 4]).ravel()
        np.testing.assert_allclose(o.twist_covariance, expected_cov, rtol=1e-12, atol=0)
        assert o.position_m[2] == 0.0 and o.pose_covariance == (0.0,) * 36
        assert j.names == JOINTS and j.positions[5] == 0.0 and j.efforts == ()
        odom_tf, axle_tf = f.transforms
        assert (odom_tf.translation_m, odom_tf.quat_wxyz) == (o.position_m, o.quat_wxyz)
        half = m.axle_rad[i] / 2  # the true axle angle, for the tf tree
        assert axle_tf.quat_wxyz == (np.cos(half), 0.0, 0.0, np.sin(half))
        assert axle_tf.translation_m == (geom.axle_separation_m / 2, 0.0, 0.0)
        assert all(type(v) is float for v in (*o.position_m, *g.quat_wxyz, *j.positions))
