"""robot_localization's own bag test (test2.bag, a Jackal): odometry velocities plus
the IMU's orientation, angular velocity and linear acceleration, in 3-D, no GPS. Its
pass rule: the final position within 0.1383 m of its EKF's final, 0.2351 m of its
UKF's (test_ekf/ukf_localization_node_bag2.yaml beside the bag)."""

from pathlib import Path

import numpy as np
import pytest
from sunsync.datasets.bags import from_ros, read_records
from sunsync.datasets.records import Odometry
from sunsync.localization.online import OnlineFuser
from sunsync.localization.sensor_set import SensorSet, fuse

EKF_FINAL_M = np.array([1.0206, 3.4292, 0.7419])
EKF_TOLERANCE_M = 0.1383
UKF_FINAL_M = np.array([1.0438, 3.4940, 0.7260])
UKF_TOLERANCE_M = 0.2351


def _sensors(path: Path, imu_use: frozenset[str]) -> SensorSet:
    odom, imu = [], []
    for topic, stamp, msg in read_records(path):
        if topic == "/jackal_velocity_controller/odom":
            odom.append(from_ros(msg, Odometry, stamp))
        elif topic == "/imu/data":
            imu.append(msg)
    return SensorSet(odometry=odom, odometry_use=frozenset({"twist"}), imu=imu, imu_use=imu_use)


@pytest.fixture
def test2(shared_data):  # type: ignore[no-untyped-def]
    return shared_data("localization", "robot_localization", "test2.bag")


def test_final_position_within_robot_localization_tolerance(test2: Path) -> None:
    use = frozenset({"orientation", "angular_velocity", "linear_acceleration"})
    fused = fuse(_sensors(test2, use), covariance_t_ns=[])
    final = np.array(fused.final_position_m)
    # the world frame starts at the first position, as robot_localization's odom frame
    assert np.allclose(fused.position_m[0], 0.0)
    assert np.linalg.norm(final - EKF_FINAL_M) < EKF_TOLERANCE_M
    assert np.linalg.norm(final - UKF_FINAL_M) < UKF_TOLERANCE_M
    # 3-D: the robot climbs 0.74 m, which only the IMU's pitch can say
    assert final[2] > 0.6


def test_without_accelerometer_follows_odometry_and_attitude(test2: Path) -> None:
    """Twist integration under the IMU's attitude alone lands within a few centimetres
    of the EKF (which trusts the wheel speeds over the vibrating accelerometer)."""
    fused = fuse(
        _sensors(test2, frozenset({"orientation", "angular_velocity"})), covariance_t_ns=[]
    )
    assert np.linalg.norm(np.array(fused.final_position_m) - EKF_FINAL_M) < 0.05


def test_online_isam2_agrees_with_batch_on_the_bag(test2: Path) -> None:
    """The same factors through iSAM2 record by record (IMU preintegration, odometry
    velocity, IMU attitude): at the keyframes both have, within 1 cm of batch LM
    (iSAM2 relinearises variables that moved more than 1 cm)."""
    use = frozenset({"orientation", "angular_velocity", "linear_acceleration"})
    sensors = _sensors(test2, use)
    batch = fuse(sensors, covariance_t_ns=[])
    online = OnlineFuser(imu_use=use)
    records = sorted([*sensors.odometry, *sensors.imu], key=lambda r: r.t_ns)
    for r in records:
        online.add(r)
        online.update()
    smoothed = online.trajectory()
    common, a, b = np.intersect1d(smoothed.t_ns, batch.t_ns, return_indices=True)
    assert len(common) > 0.95 * len(batch.t_ns)
    assert np.max(np.linalg.norm(smoothed.position_m[a] - batch.position_m[b], axis=1)) < 0.01
    latest = online.latest()
    assert latest is not None and np.all(np.linalg.eigvalsh(latest.covariance) > 0.0)
