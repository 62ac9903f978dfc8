"""Recording profiles: decimation rule, driving vs parked, what each profile keeps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sunsync.datasets import records as r
from sunsync.datasets.bags import (
    PROFILES,
    TOPICS,
    BagWriter,
    RecordingProfile,
    TopicRate,
    bag_info,
)
from sunsync.datasets.bags.profiles import Decimator, keep

NS = 1_000_000_000
T0 = 1_700_000_000 * NS


def _stamps(rate_hz: float, duration_s: float, rng: np.random.Generator | None = None) -> list[int]:
    n = round(rate_hz * duration_s)
    t = T0 + np.arange(n) * round(NS / rate_hz)
    if rng is not None:  # a real publisher's jitter, +-1 ms
        t = t + rng.integers(-1_000_000, 1_000_000, size=n)
    return [int(x) for x in t]


def _kept(profile: RecordingProfile, topic: str, stamps: list[int], *, driving: bool) -> int:
    d = Decimator(profile)
    return sum(d.keep(topic, t, driving=driving) for t in stamps)


def _kept_slow(rate_hz: float, stamps: list[int]) -> int:
    """The rule written out: the first message of each window [k P, (k + 1) P) of the
    clock is kept, P = 1 / rate in whole ns."""
    period = round(NS / rate_hz)
    windows = {t // period for t in stamps}
    return len(windows)


def test_100_hz_for_10_s_at_10_hz_keeps_100() -> None:
    profile = RecordingProfile("test", {"/imu/data": TopicRate(10.0, 1.0)})
    stamps = _stamps(100.0, 10.0)
    assert abs(_kept(profile, "/imu/data", stamps, driving=True) - 100) <= 1
    # With +-1 ms jitter the message due on a window's edge falls in it or in the one
    # before, so the kept messages are 0.09..0.11 s apart, one per window: between
    # 10 / 0.11 ~ 91 and 101 messages, never more than the rate allows.
    jittered = _stamps(100.0, 10.0, np.random.default_rng(5))
    assert 90 <= _kept(profile, "/imu/data", jittered, driving=True) <= 101


def test_decimator_matches_the_rule_written_out() -> None:
    rng = np.random.default_rng(6)
    for rate in (0.2, 1.0, 3.0, 10.0, 33.0):
        stamps = sorted(int(x) for x in T0 + rng.uniform(0, 20 * NS, size=400))
        profile = RecordingProfile("t", {"/scan": TopicRate(rate, rate)})
        assert _kept(profile, "/scan", stamps, driving=True) == _kept_slow(rate, stamps), rate


def test_decimator_equals_the_pure_rule_across_topics_and_driving_changes() -> None:
    """The decimator works out each topic's spacings once; message by message it must
    still decide as `keep` does with the profile's rate of the moment, including when
    the rover stops and starts (keep-all topics still move the last kept stamp)."""
    rng = np.random.default_rng(11)
    profile = PROFILES["mission"]
    topics = ["/imu/data", "/joint_states", "/scan", "/stereo/left/image_raw/compressed"]
    decimator = Decimator(profile)
    last: dict[str, int] = {}
    stamps = np.sort(T0 + rng.integers(0, 600 * NS, size=4000))
    driving = rng.random(stamps.size) < 0.5
    driving = np.repeat(driving[::100], 100)[: stamps.size]  # spells of 100 messages
    decided = 0
    picked = rng.choice(topics, stamps.size).tolist()
    for t, drive, topic in zip(stamps.tolist(), driving.tolist(), picked, strict=True):
        rate = profile.rate_for(topic).rate_hz(driving=drive)
        expected = keep(rate, t, last.get(topic))
        if expected:
            last[topic] = t
        assert decimator.keep(topic, t, driving=drive) == expected
        decided += expected
    assert 0 < decided < stamps.size  # the rule both kept and dropped


def test_none_keeps_all_and_zero_keeps_none() -> None:
    assert keep(None, 5, 4)
    assert not keep(0.0, 5, None)
    assert keep(1.0, 5, None)  # the first message of a topic
    assert not keep(1.0, T0 + NS - 1, T0)
    assert keep(1.0, T0 + NS, T0)
    assert keep(1.0, T0 + NS, T0 + NS - 1)  # a new window, however soon


def test_parked_odometry_keeps_the_fixes_whole_seconds() -> None:
    """Stopped at 0.2 s past a second, the 5 Hz odometry and the 1 Hz fixes must keep
    the same stamps, or a batch fusion of the bag never anchors a parked keyframe."""
    mission = PROFILES["mission"]
    d = Decimator(mission)
    odometry = [T0 + k * NS // 5 for k in range(51)]  # 10 s at 5 Hz
    fixes = [T0 + k * NS for k in range(11)]
    for t in odometry[:7]:  # driving until T0 + 1.2 s
        d.keep("/wheel_odom", t, driving=True)
    kept = [t for t in odometry[7:] if d.keep("/wheel_odom", t, driving=False)]
    assert kept == fixes[2:]


def test_parked_and_driving_rates_apply() -> None:
    mission = PROFILES["mission"]
    imu = _stamps(100.0, 10.0)
    assert abs(_kept(mission, "/imu/data", imu, driving=True) - 100) <= 1  # 10 Hz
    assert abs(_kept(mission, "/imu/data", imu, driving=False) - 10) <= 1  # 1 Hz parked
    joints = _stamps(50.0, 10.0)  # not listed: all while driving, 1 Hz parked
    assert _kept(mission, "/joint_states", joints, driving=True) == 500
    assert abs(_kept(mission, "/joint_states", joints, driving=False) - 10) <= 1
    left = _stamps(10.0, 10.0)
    assert _kept(mission, "/stereo/left/image_raw/compressed", left, driving=True) == 2  # 0.2 Hz
    assert _kept(mission, "/stereo/left/image_raw/compressed", left, driving=False) == 0


def test_mission_drops_right_camera_and_depth_and_raw_left() -> None:
    mission = PROFILES["mission"]
    frames = _stamps(10.0, 10.0)
    for topic in (
        "/stereo/right/image_raw",
        "/stereo/right/image_raw/compressed",
        "/ground_truth/depth",
        "/stereo/left/image_raw",
    ):
        for driving in (True, False):
            assert _kept(mission, topic, frames, driving=driving) == 0, topic


def test_mission_keeps_at_most_1_hz_parked() -> None:
    mission = PROFILES["mission"]
    for topic in TOPICS:
        rate = mission.rate_for(topic).parked_hz
        if topic == "/tf_static":  # latched, each publisher's transforms sent once
            assert rate is None
        else:
            assert rate is not None and rate <= 1.0, topic


def test_full_keeps_every_frame_and_minimal_no_images() -> None:
    frames = _stamps(15.0, 4.0)
    for topic in (
        "/stereo/left/image_raw",
        "/stereo/right/image_raw",
        "/stereo/left/image_raw/compressed",
        "/stereo/right/image_raw/compressed",
        "/ground_truth/depth",
    ):
        for driving in (True, False):
            assert _kept(PROFILES["full"], topic, frames, driving=driving) == len(frames), topic
            assert _kept(PROFILES["minimal"], topic, frames, driving=driving) == 0, topic


def test_writer_applies_profile_per_topic_and_driving_flag(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    rng = np.random.default_rng(9)
    with BagWriter(path, profile=PROFILES["mission"]) as bag:
        for i, t in enumerate(_stamps(100.0, 10.0)):
            bag.driving = i < 500  # drive 5 s, then park 5 s
            vec = tuple(float(v) for v in rng.normal(size=3))
            bag.write(
                "/imu/data",
                r.ImuSample(t, "imu", None, (-1.0,) + (0.0,) * 8, vec, (0.0,) * 9, vec, (0.0,) * 9),
            )
            if i % 10 == 0:
                image = np.zeros((2, 2), np.uint8)
                bag.write(
                    "/stereo/right/image_raw", r.Image(t, "cam", r.ImageEncoding.MONO8, image)
                )
    counts = {t.name: t.count for t in bag_info(path).topics}
    # 5 s at 10 Hz, then 5 s at 1 Hz parked: 50 + 5, +-1 at the switch.
    assert counts["/imu/data"] == pytest.approx(55, abs=1)
    assert "/stereo/right/image_raw" not in counts
