"""Bags nobody on this project wrote (../shared/data, see its README): every
message decodes, and bag_info's counts equal rosbags' own iteration."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from sunsync.datasets import records as r
from sunsync.datasets.bags import bag_info, format_bag_info, from_ros, read_records

BAGS = {
    "test_bag_mcap": ("bags", "test_bag_mcap"),
    "test_bag_sqlite3": ("bags", "test_bag_sqlite3"),
    "tilt_laser": ("bags", "tilt_laser.bag"),
    "nav2_turtlebot": ("bags", "nav2_turtlebot.mcap"),
    "robot_localization_test2": ("localization", "robot_localization", "test2.bag"),
}

# Counts the data README gives (independent of rosbags and of this code).
README_COUNTS = {
    "tilt_laser": {"/imu_data": 356, "/position_gps": 356, "/scan": 178},
    "nav2_turtlebot": {"/odom": 2639, "/amcl_pose": 135},
    "robot_localization_test2": {"/imu/data": 3061, "/jackal_velocity_controller/odom": 3060},
}


def _rosbags_counts(path: Path) -> Counter[str]:
    """Reference: count by iterating with rosbags' AnyReader directly."""
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return Counter(conn.topic for conn, _, _ in reader.messages())


@pytest.mark.parametrize("name", list(BAGS))
def test_every_message_decodes(shared_data, name: str) -> None:  # type: ignore[no-untyped-def]
    path = shared_data(*BAGS[name])
    decoded = Counter(topic for topic, _, msg in read_records(path) if msg is not None)
    assert decoded == _rosbags_counts(path)
    assert sum(decoded.values()) == bag_info(path).message_count


@pytest.mark.parametrize("name", list(BAGS))
def test_bag_info_counts_equal_rosbags_iteration(shared_data, name: str) -> None:  # type: ignore[no-untyped-def]
    path = shared_data(*BAGS[name])
    info = bag_info(path)
    counts = {t.name: t.count for t in info.topics}
    assert counts == dict(_rosbags_counts(path))
    assert info.message_count == sum(counts.values())
    for topic, count in README_COUNTS.get(name, {}).items():
        assert counts[topic] == count, topic


def test_rosbags_rs_bags_hold_94_types_twice(shared_data) -> None:  # type: ignore[no-untyped-def]
    for name in ("test_bag_mcap", "test_bag_sqlite3"):
        info = bag_info(shared_data(*BAGS[name]))
        assert len({t.type for t in info.topics}) == 94
        assert {t.count for t in info.topics} == {2}
        assert info.ros_version == 2
        assert info.storage == name.removeprefix("test_bag_")


def test_test2_span_and_rates(shared_data) -> None:  # type: ignore[no-untyped-def]
    info = bag_info(shared_data(*BAGS["robot_localization_test2"]))
    assert info.ros_version == 1 and info.storage == "rosbag1"
    assert info.duration_s == pytest.approx(61.2, abs=0.05)  # README: 61.2 s
    rates = {t.name: t.rate_hz for t in info.topics}
    assert rates["/imu/data"] == pytest.approx(50.0, rel=0.01)  # 3061 msgs over 61.2 s


def test_contract_topics_in_foreign_bags_become_records(shared_data) -> None:  # type: ignore[no-untyped-def]
    scans = [rec for _, _, rec in read_records(shared_data(*BAGS["tilt_laser"]), ["/scan"])]
    assert len(scans) == 178
    assert all(isinstance(s, r.LaserScan) for s in scans)
    assert {s.ranges_m.size for s in scans} == {1078}  # README: 1078 beams
    imu = [
        rec
        for _, _, rec in read_records(shared_data(*BAGS["robot_localization_test2"]), ["/imu/data"])
    ]
    assert len(imu) == 3061 and isinstance(imu[0], r.ImuSample)
    tf = [rec for _, _, rec in read_records(shared_data(*BAGS["nav2_turtlebot"]), ["/tf_static"])]
    assert isinstance(tf[0], r.TfMessage) and tf[0].transforms


def test_other_topics_convert_on_request(shared_data) -> None:  # type: ignore[no-untyped-def]
    """A ROS 1 NavSatFix on a non-contract topic comes back as a message;
    from_ros reads it as a GnssFix. README: near 47.376 N 8.550 E."""
    fixes = [
        from_ros(msg, r.GnssFix, stamp)
        for _, stamp, msg in read_records(shared_data(*BAGS["tilt_laser"]), ["/position_gps"])
    ]
    assert len(fixes) == 356
    lat = np.array([f.latitude_deg for f in fixes])
    lon = np.array([f.longitude_deg for f in fixes])
    valid = np.isfinite(lat) & (lat != 0.0)
    assert valid.any()
    # 0.01 degree is about 1 km: a generous box around the README's location.
    assert np.all(np.abs(lat[valid] - 47.376) < 0.01)
    assert np.all(np.abs(lon[valid] - 8.550) < 0.01)


def test_odometry_from_nav2_bag_reads_as_record(shared_data) -> None:  # type: ignore[no-untyped-def]
    odom = [
        from_ros(msg, r.Odometry, stamp)
        for _, stamp, msg in read_records(shared_data(*BAGS["nav2_turtlebot"]), ["/odom"])
    ]
    xy = np.array([o.position_m[:2] for o in odom])
    length_m = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    # README (evo): path length of /odom 34.32 m; evo uses xyz, z is ~0 here.
    assert length_m == pytest.approx(34.32, abs=0.01)


def test_as_dict_and_format(shared_data) -> None:  # type: ignore[no-untyped-def]
    info = bag_info(shared_data(*BAGS["nav2_turtlebot"]))
    d = json.loads(json.dumps(info.as_dict()))
    assert d["message_count"] == 8197
    assert d["start"].endswith("Z") and d["start"] < d["end"]
    assert d["duration_s"] == pytest.approx((info.end_ns - info.start_ns) / 1e9)
    assert {t["name"]: t["count"] for t in d["topics"]}["/odom"] == 2639
    assert set(d["topics"][0]) == {"name", "type", "count", "rate_hz"}
    text = format_bag_info(info)
    assert "/amcl_pose" in text and "2639" in text and "nav_msgs/msg/Odometry" in text
