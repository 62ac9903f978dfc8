"""Every record type survives write -> read through its contract topic, in both
storages, and a written bag decodes on a machine without sunsync (the custom
sunsync_msgs definitions travel inside the bag)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.typesys import Stores, get_typestore
from sunsync.datasets import records as r
from sunsync.datasets.bags import PROFILES, TOPICS, BagWriter, Storage, read_records

T0_NS = 1_750_000_000_123_456_789  # 2025-06-15, with every ns digit in use


def _f32(x: float) -> float:
    """A value float32 message fields hold exactly (BatteryState, LaserScan, grid resolution)."""
    return float(np.float32(x))


def _cases() -> dict[str, tuple[str, object]]:
    """case id -> (topic, record), non-trivial seeded values; each at its own stamp."""
    rng = np.random.default_rng(20010712)  # Hyperion's Devon Island traverse, July 2001

    def u(lo: float = -10.0, hi: float = 10.0) -> float:
        return float(rng.uniform(lo, hi))

    def vec3() -> r.Vec3:
        return (u(), u(), u())

    def quat() -> r.Quat:
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))

    def cov(n: int) -> tuple[float, ...]:
        a = rng.normal(size=(n, n))
        return tuple(float(v) for v in (a @ a.T).ravel())

    stamps = iter(T0_NS + 1_000_003 * i for i in range(1000))

    def t() -> int:
        return next(stamps)

    pixels = rng.integers(0, 256, size=(6, 5), dtype=np.uint8)
    depth = rng.uniform(0.5, 20.0, size=(4, 7)).astype(np.float32)
    depth[0, 0] = np.nan  # no depth at this pixel
    depth[1, 2] = np.inf  # sky
    ranges = rng.uniform(0.1, 30.0, size=17).astype(np.float32)
    ranges[3] = np.inf  # no return
    cells = rng.integers(-1, 101, size=(5, 8)).astype(np.int8)

    def wp(action: str) -> r.PlanWaypoint:
        return r.PlanWaypoint(t(), u(-500, 500), u(-500, 500), u(0, 0.5), u(0, 2000), action)

    def diag(level: int) -> r.DiagnosticStatus:
        return r.DiagnosticStatus(
            name=f"stereo_{level}",
            level=level,
            message="valid fraction low" if level else "ok",
            hardware_id="hyperion",
            values=(("stereo_valid_fraction", f"{u(0, 1):.3f}"), ("heartbeat", "1")),
        )

    cases: dict[str, tuple[str, object]] = {
        "clock": ("/clock", r.Clock(t())),
        "tf": (
            "/tf",
            r.TfMessage(
                (
                    r.TransformStamped(t(), "map", "odom", vec3(), quat()),
                    r.TransformStamped(t(), "odom", "base_link", vec3(), quat()),
                )
            ),
        ),
        "tf_static": (
            "/tf_static",
            r.TfMessage((r.TransformStamped(t(), "front_axle", "stereo_left", vec3(), quat()),)),
        ),
        "image_mono8": (
            "/stereo/left/image_raw",
            r.Image(t(), "stereo_left_optical", r.ImageEncoding.MONO8, pixels),
        ),
        "image_right": (
            "/stereo/right/image_raw",
            r.Image(t(), "stereo_right_optical", r.ImageEncoding.MONO8, pixels[::-1].copy()),
        ),
        "image_depth_32fc1": (
            "/ground_truth/depth",
            r.Image(t(), "stereo_left_optical", r.ImageEncoding.DEPTH_32FC1, depth),
        ),
        "compressed_jpeg": (
            "/stereo/left/image_raw/compressed",
            r.CompressedImage(t(), "stereo_left_optical", "jpeg", rng.bytes(301)),
        ),
        "compressed_png": (
            "/stereo/right/image_raw/compressed",
            r.CompressedImage(t(), "stereo_right_optical", "png", rng.bytes(77)),
        ),
        "camera_info": (
            "/stereo/left/camera_info",
            r.CameraInfo(
                t(),
                "stereo_left_optical",
                640,
                480,
                "plumb_bob",
                tuple(u(-0.1, 0.1) for _ in range(5)),
                tuple(u() for _ in range(9)),
                tuple(u() for _ in range(9)),
                tuple(u() for _ in range(12)),
            ),
        ),
        "camera_info_right": (
            "/stereo/right/camera_info",
            r.CameraInfo(
                t(),
                "stereo_right_optical",
                640,
                480,
                "plumb_bob",
                (0.0,) * 5,
                tuple(u() for _ in range(9)),
                tuple(u() for _ in range(9)),
                tuple(u() for _ in range(12)),
            ),
        ),
        "laser_scan": (
            "/scan",
            r.LaserScan(
                t(),
                "laser",
                _f32(-1.5),
                _f32(1.5),
                _f32(3.0 / 16),
                _f32(1e-4),
                _f32(0.1),
                _f32(0.05),
                _f32(30.0),
                ranges,
                rng.uniform(0, 1000, size=17).astype(np.float32),
            ),
        ),
        "gnss_fix": (
            "/gnss/fix",
            r.GnssFix(t(), "gnss", 75.43 + u(0, 0.01), -89.82 + u(0, 0.01), u(0, 300), cov(3)),
        ),
        "gnss_fix_float": (
            "/gnss/fix",
            r.GnssFix(t(), "gnss", 75.4, -89.8, 12.0, cov(3), covariance_type=2, status=0),
        ),
        "gnss_heading": (
            "/gnss/heading",
            r.GnssHeading(t(), "gnss", u(-3.1, 3.1), u(-0.5, 0.5), u(0, 0.01), u(0, 0.01)),
        ),
        "tilt": ("/tilt", r.Tilt(t(), "base_link", u(-0.6, 0.6), u(-0.6, 0.6), u(0, 1e-3))),
        "imu": (
            "/imu/data",
            r.ImuSample(t(), "imu", quat(), cov(3), vec3(), cov(3), vec3(), cov(3)),
        ),
        "imu_no_orientation": (
            "/imu/data",
            r.ImuSample(t(), "imu", None, (-1.0,) + (0.0,) * 8, vec3(), cov(3), vec3(), cov(3)),
        ),
        "joint_states": (
            "/joint_states",
            r.JointStates(
                t(),
                (*r.WHEEL_ORDER, "axle_yaw", "axle_roll"),
                tuple(u() for _ in range(6)),
                tuple(u() for _ in range(6)),
                tuple(u() for _ in range(6)),
            ),
        ),
        "wheel_odom": (
            "/wheel_odom",
            r.Odometry(t(), "odom", "base_link", vec3(), quat(), vec3(), vec3(), cov(6), cov(6)),
        ),
        "localization_odom": (
            "/localization/odometry",
            r.Odometry(t(), "map", "base_link", vec3(), quat(), vec3(), vec3(), cov(6), cov(6)),
        ),
        "ground_truth_odom": (
            "/ground_truth/odometry",
            r.Odometry(t(), "map", "base_link", vec3(), quat(), vec3(), vec3(), cov(6), cov(6)),
        ),
        "cmd_arc": ("/cmd_arc", r.CmdArc(t(), "base_link", u(0, 0.5), u(-0.3, 0.3))),
        "battery_a": (
            "/power/bus_a",
            r.BatteryState(
                t(), "bus_a", _f32(u(40, 56)), _f32(u(-5, 5)), _f32(u(0, 20)), 20.0, _f32(0.73)
            ),
        ),
        "battery_b": (
            "/power/bus_b",
            r.BatteryState(
                t(), "bus_b", _f32(u(40, 56)), _f32(u(-5, 5)), _f32(u(0, 20)), 20.0, _f32(0.41)
            ),
        ),
        "power_telemetry": (
            "/power/telemetry",
            r.PowerTelemetry(t(), (u(0, 300), u(0, 300)), (u(0, 280), u(0, 280)), u(), u()),
        ),
        "hardware_status": (
            "/hardware/status",
            r.HardwareStatus(
                t(),
                True,
                (True, False, True, True),
                (u(), u(), u(), u()),
                (("battery_a", u(-20, 40)), ("amplifier_fl", u(-20, 60))),
            ),
        ),
        "traversability": (
            "/traversability",
            r.OccupancyGrid(t(), "odom", _f32(0.2), vec3(), quat(), cells),
        ),
        "certainty": (
            "/traversability/certainty",
            r.OccupancyGrid(t(), "odom", _f32(0.25), vec3(), quat(), cells[::-1].copy()),
        ),
        "plan": (
            "/plan",
            r.Path(t(), "map", tuple(r.PoseStamped(t(), "map", vec3(), quat()) for _ in range(3))),
        ),
        "plan_waypoints": (
            "/plan/waypoints",
            r.PlanWaypoints(t(), "map", (wp("drive"), wp("charge"), wp("wait"))),
        ),
        "executive_status": (
            "/executive/status",
            r.ExecutiveStatus(t(), 4, u(-600, 600), u(-50, 400), 2),
        ),
        "bumper_obstacle": ("/bumper", r.BumperEvent(t(), "laser", True, u(0, 3), u(-1, 1))),
        "bumper_clear": ("/bumper", r.BumperEvent(t(), "laser", False, None, None)),
        "operator_mode": (
            "/operator/command",
            r.OperatorCommand(t(), requested_mode=r.AutonomyMode.MONITORED_TELEOP),
        ),
        "operator_arc": (
            "/operator/command",
            r.OperatorCommand(t(), arc=r.TeleopArc(u(0, 0.5), u(-0.2, 0.2))),
        ),
        "operator_wheels": (
            "/operator/command",
            r.OperatorCommand(
                t(),
                requested_mode=r.AutonomyMode.SAFEGUARDED_TELEOP,
                wheel_speeds_radps=(u(), u(), u(), u()),
            ),
        ),
        "autonomy_mode": (
            "/autonomy/mode",
            r.AutonomyModeState(t(), r.AutonomyMode.SAFEGUARDED_TELEOP),
        ),
        "link_up": ("/link", r.LinkState(t(), True)),
        "link_down": ("/link", r.LinkState(t(), False)),
        "diagnostics": ("/diagnostics", r.Diagnostics(t(), (diag(0), diag(1), diag(2)))),
        "rocks": (
            "/ground_truth/rocks",
            r.RockList(
                t(),
                "map",
                tuple(r.Rock(i, vec3(), u(0.1, 0.6), u(0.05, 0.4)) for i in (3, 17, 4)),
            ),
        ),
        "rocks_empty": ("/ground_truth/rocks", r.RockList(t(), "map", ())),
        "contact": (
            "/ground_truth/collisions",
            r.Contact(
                t(), "map", "front_axle", "rock_17", vec3(), (0.0, 0.6, 0.8), u(0, 500), 0.003
            ),
        ),
    }
    return cases


CASES = _cases()

# Orientation-only Imu records pass through a quaternion and back through atan2:
# exact to a few float64 ulps of the angle, far below any sensor's noise.
ANGLE_TOL_RAD = 1e-12


def _assert_same(read: object, written: object) -> None:
    if isinstance(written, r.Tilt | r.GnssHeading):
        assert type(read) is type(written)
        for name in written.__dataclass_fields__:
            a, b = getattr(read, name), getattr(written, name)
            if name.endswith("_rad"):
                assert math.isclose(a, b, abs_tol=ANGLE_TOL_RAD), name
            else:
                assert a == b, name
    else:
        assert read == written


def test_cases_cover_every_record_type_and_topic() -> None:
    written_types = {type(rec) for _, rec in CASES.values()}
    assert written_types == set(r.TOPIC_RECORD_TYPES)
    assert {topic for topic, _ in CASES.values()} == set(TOPICS)
    encodings = {rec.encoding for _, rec in CASES.values() if isinstance(rec, r.Image)}
    assert {r.ImageEncoding.MONO8, r.ImageEncoding.DEPTH_32FC1} <= encodings


@pytest.fixture(scope="module", params=list(Storage), ids=[s.value for s in Storage])
def written_bag(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    storage: Storage = request.param
    path = tmp_path_factory.mktemp(f"roundtrip_{storage.value}") / "bag"
    with BagWriter(path, storage, PROFILES["full"]) as bag:
        for topic, record in CASES.values():
            assert bag.write(topic, record), topic
    read = list(read_records(path))
    return storage, path, read


@pytest.mark.parametrize("case", list(CASES))
def test_round_trip(written_bag, case: str) -> None:  # type: ignore[no-untyped-def]
    _, _, read = written_bag
    topic, written = CASES[case]
    stamp = written.transforms[-1].t_ns if isinstance(written, r.TfMessage) else written.t_ns
    matches = [rec for t, s, rec in read if t == topic and s == stamp]
    assert len(matches) == 1, f"{case}: expected one message on {topic} at {stamp} ns"
    _assert_same(matches[0], written)


def test_read_back_is_complete_and_time_ordered(written_bag) -> None:  # type: ignore[no-untyped-def]
    _, _, read = written_bag
    assert len(read) == len(CASES)
    stamps = [s for _, s, _ in read]
    assert stamps == sorted(stamps)


def test_topic_filter(written_bag) -> None:  # type: ignore[no-untyped-def]
    _, path, _ = written_bag
    got = list(read_records(path, topics=["/link", "/clock"]))
    assert [t for t, _, _ in got] == ["/clock", "/link", "/link"]
    assert [rec.up for t, _, rec in got if t == "/link"] == [True, False]


@pytest.mark.parametrize("default", [None, Stores.ROS2_JAZZY], ids=["no-default", "plain-jazzy"])
def test_bag_decodes_without_sunsync_typestore(written_bag, default) -> None:  # type: ignore[no-untyped-def]
    """A fresh AnyReader with nothing of ours registered (no default typestore, or
    rosbags' plain Jazzy one) builds every type, sunsync_msgs included, from the
    definitions in the bag."""
    _, path, _ = written_bag
    decoded: dict[str, list[object]] = {}
    typestore = None if default is None else get_typestore(default)
    with AnyReader([Path(path)], default_typestore=typestore) as reader:
        assert all(c.msgdef.data for c in reader.connections)
        for conn, _, raw in reader.messages():
            decoded.setdefault(conn.msgtype, []).append(reader.deserialize(raw, conn.msgtype))
    assert sum(len(v) for v in decoded.values()) == len(CASES)
    telemetry = decoded["sunsync_msgs/msg/PowerTelemetry"][0]
    _, want = CASES["power_telemetry"]
    assert telemetry.load_w == want.load_w  # type: ignore[attr-defined]
    assert tuple(telemetry.array_input_w) == want.array_input_w  # type: ignore[attr-defined]
    waypoints = decoded["sunsync_msgs/msg/PlanWaypoints"][0]
    assert [w.action for w in waypoints.waypoints] == ["drive", "charge", "wait"]  # type: ignore[attr-defined]
    assert waypoints.waypoints[0].ACTION_CHARGE == "charge"  # type: ignore[attr-defined]
    for name in ("HardwareStatus", "ExecutiveStatus", "BumperEvent", "OperatorCommand", "Contact"):
        assert f"sunsync_msgs/msg/{name}" in decoded


def test_bags_are_zstd_compressed(written_bag) -> None:  # type: ignore[no-untyped-def]
    storage, path, _ = written_bag
    if storage is Storage.MCAP:
        mcap = McapReader(path / f"{path.name}.mcap")
        mcap.open()
        try:
            assert mcap.chunks
            assert {c.compression for c in mcap.chunks} == {"zstd"}
        finally:
            mcap.close()
    else:
        meta = (path / "metadata.yaml").read_text()
        assert "compression_mode: message" in meta
        assert "compression_format: zstd" in meta
