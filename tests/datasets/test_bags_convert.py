"""Record <-> ROS message conventions: rotations, orientation-only Imu, images,
the contract table and the custom message definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sunsync.datasets import records as r
from sunsync.datasets.bags import TOPICS, make_typestore
from sunsync.datasets.bags.contract import custom_msg_types
from sunsync.datasets.bags.convert import (
    CONVERTERS,
    NOT_PROVIDED,
    UNKNOWN_VARIANCE_RAD2,
    from_ros,
    new_message,
    quat_from_rpy,
    rpy_from_quat,
    to_ros,
)
from sunsync.datasets.errors import BagFormatError

# float64 trigonometry on angles of order 1 rad: a few ulps.
QUAT_TOL = 1e-12


@pytest.fixture(scope="module")
def typestore():  # type: ignore[no-untyped-def]
    return make_typestore()


def test_quat_from_rpy_matches_scipy_intrinsic_zyx() -> None:
    """scipy (an independent implementation): intrinsic 'ZYX' with (yaw, pitch, roll)."""
    rng = np.random.default_rng(7)
    for roll, pitch, yaw in rng.uniform(-math.pi, math.pi, size=(200, 3)) * (1, 0.49, 1):
        x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
        got = np.array(quat_from_rpy(roll, pitch, yaw))
        want = np.array([w, x, y, z])
        assert min(np.abs(got - want).max(), np.abs(got + want).max()) < QUAT_TOL


def test_rpy_from_quat_inverts_quat_from_rpy_and_matches_scipy() -> None:
    rng = np.random.default_rng(8)
    angles = rng.uniform(-1, 1, size=(200, 3)) * (math.pi, math.pi / 2 - 1e-6, math.pi)
    for roll, pitch, yaw in angles:
        q = quat_from_rpy(roll, pitch, yaw)
        assert np.allclose(rpy_from_quat(q), (roll, pitch, yaw), rtol=0, atol=QUAT_TOL)
        w, x, y, z = q
        yaw_s, pitch_s, roll_s = Rotation.from_quat([x, y, z, w]).as_euler("ZYX")
        assert np.allclose((roll_s, pitch_s, yaw_s), (roll, pitch, yaw), rtol=0, atol=1e-9)


def test_pitch_stays_accurate_near_vertical() -> None:
    pitch = math.radians(89.9999)
    _, got, _ = rpy_from_quat(quat_from_rpy(0.0, pitch, 0.3))
    # asin(-R20) would lose about half of float64's digits here (~1e-8 rad).
    assert abs(got - pitch) < 1e-11


def test_tilt_is_orientation_only_imu_with_unknown_yaw(typestore) -> None:  # type: ignore[no-untyped-def]
    msg = to_ros(r.Tilt(1, "base_link", 0.1, -0.2, 4e-4), typestore)
    cov = np.asarray(msg.orientation_covariance).reshape(3, 3)
    assert cov[0, 0] == cov[1, 1] == 4e-4  # roll, pitch
    assert cov[2, 2] == UNKNOWN_VARIANCE_RAD2 >= 1e6  # yaw unknown
    assert msg.angular_velocity_covariance[0] == NOT_PROVIDED == -1.0
    assert msg.linear_acceleration_covariance[0] == -1.0
    q = msg.orientation
    roll, pitch, yaw = rpy_from_quat((q.w, q.x, q.y, q.z))
    assert math.isclose(roll, 0.1, abs_tol=QUAT_TOL)
    assert math.isclose(pitch, -0.2, abs_tol=QUAT_TOL)
    assert abs(yaw) < QUAT_TOL


def test_gnss_heading_is_enu_yaw_with_unknown_roll(typestore) -> None:  # type: ignore[no-untyped-def]
    heading = r.GnssHeading(1, "gnss", math.pi / 2, 0.0, 1e-4, 4e-4)  # facing north
    msg = to_ros(heading, typestore)
    cov = np.asarray(msg.orientation_covariance).reshape(3, 3)
    assert cov[0, 0] == UNKNOWN_VARIANCE_RAD2  # roll unknown
    assert cov[1, 1] == 4e-4  # pitch
    assert cov[2, 2] == 1e-4  # yaw
    assert msg.angular_velocity_covariance[0] == -1.0
    assert msg.linear_acceleration_covariance[0] == -1.0
    q = msg.orientation
    forward = Rotation.from_quat([q.x, q.y, q.z, q.w]).apply([1.0, 0.0, 0.0])
    # REP-103 ENU: yaw pi/2 turns the body x axis from east to north (+y).
    assert np.allclose(forward, [0.0, 1.0, 0.0], atol=QUAT_TOL)


def test_imu_without_orientation_marks_it_not_provided(typestore) -> None:  # type: ignore[no-untyped-def]
    sample = r.ImuSample(
        1, "imu", None, (0.0,) * 9, (0.1, 0.2, 0.3), (0.01,) * 9, (0.0, 0.0, 9.8), (0.1,) * 9
    )
    msg = to_ros(sample, typestore)
    assert msg.orientation_covariance[0] == -1.0
    back = from_ros(msg, r.ImuSample, 1)
    assert back.quat_wxyz is None
    assert back.angular_velocity_radps == (0.1, 0.2, 0.3)


def test_image_with_row_padding_and_big_endian_decodes(typestore) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(11)
    want = rng.integers(0, 65535, size=(3, 4), dtype=np.uint16)
    step = 4 * 2 + 6  # 6 bytes of padding per row
    rows = np.zeros((3, step), dtype=np.uint8)
    rows[:, :8] = want.astype(">u2").view(np.uint8).reshape(3, 8)
    msg = new_message(
        typestore,
        "sensor_msgs/msg/Image",
        height=3,
        width=4,
        encoding="mono16",
        is_bigendian=1,
        step=step,
        data=rows.ravel(),
    )
    image = from_ros(msg, r.Image, 0)
    assert image.encoding is r.ImageEncoding.MONO16
    assert image.pixels.dtype == np.uint16
    assert np.array_equal(image.pixels, want)


def test_rgb8_image_round_trips(typestore) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(12)
    pixels = rng.integers(0, 256, size=(2, 3, 3), dtype=np.uint8)
    image = r.Image(4, "cam", r.ImageEncoding.RGB8, pixels)
    msg = to_ros(image, typestore)
    assert msg.step == 9
    assert from_ros(msg, r.Image, 4) == image


@pytest.mark.parametrize(
    ("record", "field"),
    [
        (r.GnssFix(1, "gnss", 1.0, 2.0, 3.0, (1.0,) * 8), "position_covariance_m2"),
        (
            r.Odometry(
                1, "o", "b", (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), (0, 0, 0), (0.0,) * 9, (0.0,) * 36
            ),
            "pose_covariance",
        ),
        (r.Image(1, "cam", r.ImageEncoding.MONO8, np.zeros((2, 2), np.float32)), "dtype"),
        (r.Image(1, "cam", r.ImageEncoding.RGB8, np.zeros((2, 2), np.uint8)), "shape"),
        (
            r.OccupancyGrid(1, "o", 0.2, (0, 0, 0), (1, 0, 0, 0), np.zeros((2, 2), np.int16)),
            "int8",
        ),
    ],
)
def test_fields_that_do_not_fit_their_message_raise(typestore, record, field) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(BagFormatError, match=field):
        to_ros(record, typestore)


def test_unknown_mode_and_encoding_raise(typestore) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(BagFormatError, match="TURBO"):
        from_ros(
            new_message(typestore, "std_msgs/msg/String", data="TURBO"), r.AutonomyModeState, 0
        )
    with pytest.raises(BagFormatError, match="yuv422"):
        from_ros(new_message(typestore, "sensor_msgs/msg/Image", encoding="yuv422"), r.Image, 0)
    with pytest.raises(BagFormatError, match="GnssFix"):
        from_ros(new_message(typestore, "std_msgs/msg/Bool"), r.GnssFix, 0)


def test_headerless_types_take_the_bag_stamp(typestore) -> None:  # type: ignore[no-untyped-def]
    msg = to_ros(r.AutonomyModeState(123, r.AutonomyMode.AUTONOMOUS), typestore)
    assert msg.data == "AUTONOMOUS"  # the enum's NAME
    assert from_ros(msg, r.AutonomyModeState, 456).t_ns == 456
    assert from_ros(to_ros(r.LinkState(1, True), typestore), r.LinkState, 789).t_ns == 789


def test_contract_types_exist_and_match_converters(typestore) -> None:  # type: ignore[no-untyped-def]
    assert set(CONVERTERS) == set(r.TOPIC_RECORD_TYPES)
    for topic, spec in TOPICS.items():
        assert spec.ros_type in typestore.fielddefs, topic
        assert CONVERTERS[spec.record_type].ros_type == spec.ros_type, topic
        ros_type, record_type = spec  # a (ROS type, record class) pair
        assert (ros_type, record_type) == (spec.ros_type, spec.record_type)
    assert TOPICS["/gnss/fix"] == ("sensor_msgs/msg/NavSatFix", r.GnssFix)
    assert TOPICS["/tilt"] == ("sensor_msgs/msg/Imu", r.Tilt)
    assert TOPICS["/ground_truth/odometry"] == ("nav_msgs/msg/Odometry", r.Odometry)
    assert TOPICS["/stereo/left/image_raw/compressed"].record_type is r.CompressedImage


def test_custom_messages_are_packaged_with_headers() -> None:
    typs = custom_msg_types()
    custom = {
        spec.ros_type for spec in TOPICS.values() if spec.ros_type.startswith("sunsync_msgs/")
    }
    assert custom <= set(typs)
    assert set(typs) == custom | {"sunsync_msgs/msg/PlanWaypoint"}
    for name in custom:
        _, fields = typs[name]
        assert fields[0] == ("header", fields[0][1]), name
        assert fields[0][1][1] == "std_msgs/msg/Header", name
