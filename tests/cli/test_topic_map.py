"""The topic map: the issue's form parses, every example parses, mistakes are
typed errors naming file, field and value, and extrinsics come out right (from
the map's rpy_rad, or composed through /tf_static) against slow references."""

import itertools
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from sunsync.datasets.bags.io import read_records
from sunsync.datasets.errors import TopicMapError
from sunsync.datasets.records import TfMessage, TransformStamped
from sunsync.localization.alignment import Alignment, quat_to_matrix

from sunsync.bag_sensors import read_bag_sensors, static_extrinsic
from sunsync.topic_map import parse_topic_map, topic_map_from_text

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "topics"

ISSUE_FORM = """
[sensors.imu]
topic = "/imu/data"
use = ["orientation", "angular_velocity", "linear_acceleration"]
T_base_sensor = { xyz_m = [0.10, 0.0, 0.30], rpy_rad = [0.0, 0.0, 1.5707963] }

[sensors.odometry]
topic = "/jackal_velocity_controller/odom"
use = ["twist"]            # or ["pose", "twist"]

[sensors.gnss]             # optional
topic = "/fix"

[ground_truth]             # optional
topic = "/ground_truth/odometry"
"""


def _rot(axis: int, angle: float) -> np.ndarray:
    """The elementary rotation about x (0), y (1) or z (2), written out."""
    c, s = np.cos(angle), np.sin(angle)
    return [
        np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    ][axis]


def test_the_issue_form_parses() -> None:
    tm = topic_map_from_text(ISSUE_FORM, "issue.toml")
    assert set(tm.sensors) == {"imu", "odometry", "gnss"}
    assert tm.sensors["imu"].use == {"orientation", "angular_velocity", "linear_acceleration"}
    assert tm.sensors["odometry"].use == {"twist"}
    assert tm.sensors["gnss"].T_base_sensor is None  # from /tf_static
    assert tm.ground_truth is not None and tm.ground_truth.topic == "/ground_truth/odometry"
    assert tm.ground_truth.align is Alignment.SE3
    assert tm.base_frame == "base_link"
    t = tm.sensors["imu"].T_base_sensor
    assert t is not None and t.xyz_m == (0.10, 0.0, 0.30)
    # yaw 90 deg: the sensor's x axis is base_link's y axis (1e-7: the TOML's 8 digits of pi/2)
    r = quat_to_matrix(np.array([t.quat_wxyz]))[0]
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-7)


@pytest.mark.parametrize("seed", range(5))
def test_rpy_is_rz_ry_rx_as_ros(seed: int) -> None:
    roll, pitch, yaw = (float(a) for a in np.random.default_rng(seed).uniform(-1.5, 1.5, 3))
    text = f"""[sensors.tilt]
topic = "/tilt"
T_base_sensor = {{ rpy_rad = [{roll!r}, {pitch!r}, {yaw!r}] }}
"""
    t = topic_map_from_text(text).sensors["tilt"].T_base_sensor
    assert t is not None
    expected = _rot(2, yaw) @ _rot(1, pitch) @ _rot(0, roll)
    # 1e-12: float64 round-off of a unit quaternion, far below any angle that matters
    np.testing.assert_allclose(quat_to_matrix(np.array([t.quat_wxyz]))[0], expected, atol=1e-12)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.stem)
def test_every_example_parses(path: Path) -> None:
    tm = parse_topic_map(path)
    assert tm.sensors
    assert len(tm.sha256) == 64


def test_the_content_hash_follows_the_text() -> None:
    a = topic_map_from_text(ISSUE_FORM)
    b = topic_map_from_text(ISSUE_FORM + "\n# a comment\n")
    assert a.sha256 != b.sha256
    assert a.sha256 == topic_map_from_text(ISSUE_FORM).sha256


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ('[sensors.imu]\ntopic = "/imu"\nuse = ["orientation"]\nrate_hz = 5\n', "'rate_hz'"),
        ('[sensors.lidar]\ntopic = "/scan"\n', "'lidar'"),
        ('[sensors.imu]\ntopic = "imu/data"\n', "sensors.imu.topic"),
        ('[sensors.imu]\ntopic = "/imu"\nuse = ["magnetometer"]\n', "'magnetometer'"),
        ('[sensors.odometry]\ntopic = "/odom"\nuse = ["pose"]\n', "sensors.odometry.use"),
        ('[sensors.gnss]\ntopic = "/fix"\nuse = ["twist"]\n', "'use'"),
        (
            '[sensors.gnss]\ntopic = "/fix"\nT_base_sensor = { xyz_m = [0, 0] }\n',
            "sensors.gnss.T_base_sensor.xyz_m",
        ),
        (
            '[sensors.gnss]\ntopic = "/fix"\nT_base_sensor = { rpy_deg = [0, 0, 0] }\n',
            "'rpy_deg'",
        ),
        (
            '[sensors.gnss]\ntopic = "/fix"\n[ground_truth]\ntopic = "/gt"\nalign = "affine"\n',
            "'affine'",
        ),
        (
            '[sensors.gnss]\ntopic = "/fix"\n[ground_truth]\ntopic = "/gt"\nmax_diff_s = 0\n',
            "max_diff_s",
        ),
        (
            '[sensors.gnss]\ntopic = "/fix"\nenu_origin = { latitude_deg = 95, longitude_deg = 0 }',
            "sensors.gnss.enu_origin",
        ),
        (
            '[sensors.gnss]\ntopic = "/fix"\nenu_origin = { lat = 75.0, longitude_deg = 0 }\n',
            "'lat'",
        ),
        ('[sensors.tilt]\ntopic = "/tilt"\nenu_origin = { latitude_deg = 75 }\n', "'enu_origin'"),
        ('[ground_truth]\ntopic = "/gt"\n', "maps no sensor"),
        ('sensor = 1\n[sensors.gnss]\ntopic = "/fix"\n', "'sensor'"),
        ("[sensors.gnss\n", "not valid TOML"),
    ],
)
def test_mistakes_are_typed_errors_naming_the_file_and_field(text: str, named: str) -> None:
    with pytest.raises(TopicMapError) as err:
        topic_map_from_text(text, "my_topics.toml")
    assert "my_topics.toml" in str(err.value)
    assert named in str(err.value)


def test_the_gnss_enu_origin_parses_and_reaches_the_sensor_set(
    shared_data: Callable[..., Path],
) -> None:
    """enu_origin (WGS84 degrees, altitude optional) becomes the SensorSet's ENU frame;
    without it the frame is left to the fusion (the first fix)."""
    text = (EXAMPLES / "tilt_laser.toml").read_text()
    tm = topic_map_from_text(
        text + "enu_origin = { latitude_deg = 47.3763, longitude_deg = 8.5503 }\n", "t.toml"
    )
    assert tm.sensors["gnss"].enu_origin == (47.3763, 8.5503, 0.0)
    bag = shared_data("bags", "tilt_laser.bag")
    frame = read_bag_sensors(bag, tm).sensors.enu_frame
    assert frame is not None
    assert (frame.latitude_deg, frame.longitude_deg, frame.altitude_m) == (47.3763, 8.5503, 0.0)
    assert (
        read_bag_sensors(bag, parse_topic_map(EXAMPLES / "tilt_laser.toml")).sensors.enu_frame
        is None
    )


def test_read_messages_decodes_any_topic_as_read_records_does(
    shared_data: Callable[..., Path],
) -> None:
    """The one message loop (datasets.bags.io.read_messages): the same messages, stamps
    and order as read_records, decoded but not turned into records."""
    from contextlib import closing

    from sunsync.datasets.bags.io import open_reader, read_messages

    bag = shared_data("bags", "tilt_laser.bag")
    with closing(open_reader(bag)) as reader:
        raw = [(c.topic, t, m) for c, t, m in read_messages(reader, ["/imu_data", "/position_gps"])]
    records = list(read_records(bag, ["/imu_data", "/position_gps"]))
    assert [(topic, t) for topic, t, _ in raw] == [(topic, t) for topic, t, _ in records]
    assert len(raw) == 712  # 356 of each (data README)
    assert all(hasattr(m, "header") for _, _, m in raw)  # rosbags messages, not records


def test_a_missing_file_says_what_to_pass(tmp_path: Path) -> None:
    with pytest.raises(TopicMapError, match="does not exist; pass --topics"):
        parse_topic_map(tmp_path / "nope.toml")


def _tf(parent: str, child: str, xyz: tuple[float, float, float], yaw: float) -> TransformStamped:
    q = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    return TransformStamped(0, parent, child, xyz, q)  # type: ignore[arg-type]


def _matrix(tf: TransformStamped) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(np.array([tf.quat_wxyz]))[0]
    m[:3, 3] = tf.translation_m
    return m


def test_static_extrinsic_composes_the_tree_like_a_hand_chain() -> None:
    # base_link -> mast -> gnss, and base_link -> imu_link; the lookup from base to gnss
    # walks two edges, from imu_link to gnss goes up and down through base_link.
    mast = _tf("base_link", "mast", (0.1, 0.0, 0.5), 0.3)
    gnss = _tf("/mast", "gnss", (0.0, 0.2, 0.4), -1.1)  # ROS 1 style leading slash
    imu = _tf("base_link", "imu_link", (-0.2, 0.05, 0.1), 2.0)
    static = [TfMessage((mast, imu)), TfMessage((gnss,))]
    got = static_extrinsic("base_link", "gnss", static)
    assert got is not None
    hand = _matrix(mast) @ _matrix(gnss)
    # 1e-12 m and rad: float64 round-off of two products of 4x4 matrices
    np.testing.assert_allclose(got.xyz_m, hand[:3, 3], atol=1e-12)
    np.testing.assert_allclose(
        quat_to_matrix(np.array([got.quat_wxyz]))[0], hand[:3, :3], atol=1e-12
    )
    across = static_extrinsic("imu_link", "gnss", static)
    assert across is not None
    hand = np.linalg.inv(_matrix(imu)) @ _matrix(mast) @ _matrix(gnss)
    np.testing.assert_allclose(across.xyz_m, hand[:3, 3], atol=1e-12)
    assert static_extrinsic("base_link", "camera", static) is None  # not in the tree


def test_a_sensor_pose_comes_from_the_bags_tf_static_when_the_map_has_none(
    shared_data: Callable[..., Path],
) -> None:
    # nav2_turtlebot's /odom reports in base_link; with base_frame the OAK-D's IMU frame,
    # the odometry's pose is looked up through four edges of the bag's real /tf_static.
    bag = shared_data("bags", "nav2_turtlebot.mcap")
    tm = topic_map_from_text(
        'base_frame = "oakd_imu_frame"\n[sensors.odometry]\ntopic = "/odom"\n', "map.toml"
    )
    got = read_bag_sensors(bag, tm).sensors.extrinsics["odometry"]
    (static,) = [m for _, _, m in read_records(bag, ["/tf_static"])]
    edge = {(t.parent_frame_id, t.child_frame_id): _matrix(t) for t in static.transforms}
    chain = ("base_link", "shell_link", "oakd_camera_bracket", "oakd_link", "oakd_imu_frame")
    t_base_imu = np.eye(4)
    for parent, child in itertools.pairwise(chain):
        t_base_imu = t_base_imu @ edge[(parent, child)]
    hand = np.linalg.inv(t_base_imu)  # base_link's pose in the OAK-D IMU frame
    # 1e-9 m and rad: float64 round-off through five 4x4 products and an inverse
    np.testing.assert_allclose(got.xyz_m, hand[:3, 3], atol=1e-9)
    np.testing.assert_allclose(
        quat_to_matrix(np.array([got.quat_wxyz]))[0], hand[:3, :3], atol=1e-9
    )


def test_a_frame_outside_tf_static_says_which_line_to_add(shared_data: Callable[..., Path]) -> None:
    bag = shared_data("bags", "tilt_laser.bag")  # no /tf_static; its IMU is in /base_imu
    tm = topic_map_from_text('[sensors.imu]\ntopic = "/imu_data"\n', "map.toml")
    with pytest.raises(TopicMapError, match=r"frame 'base_imu'.*add T_base_sensor.*map\.toml"):
        read_bag_sensors(bag, tm)
    wrong = topic_map_from_text('[sensors.gnss]\ntopic = "/imu_data"\n', "map.toml")
    with pytest.raises(TopicMapError, match=r"is sensor_msgs/msg/Imu, but sensors\.gnss reads"):
        read_bag_sensors(bag, wrong)
