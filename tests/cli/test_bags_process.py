"""`sunsync bags process` on a real dask.distributed LocalCluster with 2 workers,
over the real bags in ../shared/data/bags with their example topic maps; bad
bags (truncated, corrupt, missing a mapped topic) fail alone, with a reason;
re-runs reuse outputs only while bag, map and outputs are unchanged."""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sunsync.datasets.bags.convert import from_ros
from sunsync.datasets.bags.io import read_records
from sunsync.datasets.bodies import Body
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.records import GnssFix
from sunsync.localization.alignment import quat_to_matrix
from sunsync.localization.trajectory_io import read_bag_topic, read_tum
from typer.testing import CliRunner

from sunsync.bags_process import discover_bags, output_names, process_bags
from sunsync.cli import app

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "topics"
runner = CliRunner()
Locate = Callable[..., Path]


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A real LocalCluster: 2 worker processes, one thread each."""
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address="127.0.0.1:0",
        silence_logs=logging.CRITICAL,
    ) as cluster:
        yield cluster.scheduler_address


def _run(bags: list[Path], topics: Path, out: Path, scheduler: str) -> dict[str, Any]:
    summary = process_bags(bags, topics, out, scheduler=scheduler)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["bags"] == json.loads(json.dumps(summary["bags"]))
    return summary


def _check_outputs(entry: dict[str, Any]) -> None:
    """TUM, odometry bag, per-bag summary and final position agree with each other."""
    tum = read_tum(entry["trajectory"])
    assert len(tum) == entry["poses"] >= 2
    bag = read_bag_topic(entry["odometry_bag"], "/localization/odometry")
    np.testing.assert_array_equal(bag.t_ns, tum.t_ns)
    # TUM is written with repr() of each float: exact round trip
    np.testing.assert_allclose(bag.positions_m, tum.positions_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(entry["final_position_m"], tum.positions_m[-1], atol=1e-12)
    per_bag = json.loads((Path(entry["output_dir"]) / "summary.json").read_text())
    assert per_bag["status"] == "ok"
    assert per_bag["final_position_m"] == entry["final_position_m"]


@pytest.fixture(scope="module")
def _processed() -> dict[str, dict[str, Any]]:
    return {}


@pytest.fixture
def real_bags(
    shared_data: Locate,
    scheduler: str,
    _processed: dict[str, dict[str, Any]],
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, dict[str, Any]]:
    """Every bag of ../shared/data/bags, processed once in one batch, each with its
    example topic map (`--topics examples/topics`): entries by bag name."""
    if not _processed:
        out = tmp_path_factory.mktemp("real_bags")
        summary = _run([shared_data("bags")], EXAMPLES, out, scheduler)
        _processed.update({Path(e["path"]).name: e for e in summary["bags"]})
    return _processed


def test_every_real_bag_is_processed_with_its_topic_map(
    real_bags: dict[str, dict[str, Any]],
) -> None:
    status = {name: e["status"] for name, e in real_bags.items()}
    assert status == {
        "tilt_laser.bag": "ok",
        "nav2_turtlebot.mcap": "ok",
        "test_bag_mcap": "failed",
        "test_bag_sqlite3": "failed",
    }, {name: e["reason"] for name, e in real_bags.items()}


def test_nav2_turtlebot_succeeds_from_odometry_alone(
    shared_data: Locate, real_bags: dict[str, dict[str, Any]]
) -> None:
    entry = real_bags["nav2_turtlebot.mcap"]
    assert entry["status"] == "ok", entry["reason"]
    assert entry["reason"] is None
    assert entry["messages"] == {"odometry": 2639}
    _check_outputs(entry)
    # Odometry alone: the world frame is the first odometry pose's, so the final position
    # is /odom's own displacement in its first pose's axes (5 cm: keyframe smoothing only).
    odom = read_bag_topic(shared_data("bags", "nav2_turtlebot.mcap"), "/odom")
    r0 = quat_to_matrix(odom.quat_wxyz[:1])[0]
    expected = r0.T @ (odom.positions_m[-1] - odom.positions_m[0])
    np.testing.assert_allclose(entry["final_position_m"], expected, atol=0.05)
    m = entry["metrics"]
    assert m["reference"] == "/amcl_pose" and m["align"] == "se3"
    assert m["pairs"] >= 40  # AMCL's 135 poses over 97 s, 0.1 s association window
    # evo finds 0.512 m for all of /odom against AMCL (data README); at the keyframes, the
    # same odometry must land within 0.1 m of that
    assert abs(m["ape"]["rmse"] - 0.512301) < 0.1


def test_tilt_laser_succeeds_from_imu_and_gnss(
    shared_data: Locate, real_bags: dict[str, dict[str, Any]]
) -> None:
    entry = real_bags["tilt_laser.bag"]
    assert entry["status"] == "ok", entry["reason"]
    assert entry["messages"] == {"imu": 356, "gnss": 356}
    assert entry["metrics"] is None  # no ground truth in this bag
    _check_outputs(entry)
    # With the IMU's orientation fused the axes are ENU and the origin is the first fused
    # position: the fused track follows the GNSS track's own ENU displacement (34 m; the
    # altitude falls 27.3 m). A frame mistake (the first pose's axes, turned by the IMU's
    # initial yaw of -73 deg) would be off by about 40 m.
    bag = shared_data("bags", "tilt_laser.bag")
    gnss = [from_ros(m, GnssFix, t) for _, t, m in read_records(bag, ["/position_gps"])]
    lla = np.array([(g.latitude_deg, g.longitude_deg, g.altitude_m) for g in gnss])
    t_gnss = np.array([g.t_ns for g in gnss], dtype=np.int64)
    enu = EnuFrame(Body.EARTH, *lla[0]).to_enu(lla[:, 0], lla[:, 1], lla[:, 2])
    tum = read_tum(entry["trajectory"])
    at_keys = np.column_stack([np.interp(tum.t_ns, t_gnss, enu[:, c]) for c in range(3)])
    # The fused origin sits on the first fix: 1 m is the fixes' own scatter (float32
    # latitude steps of 0.42 m; the MTi-G's 4 Hz GPS updates with a 0.7 m sawtooth between).
    # The zero-velocity prior this replaces held it 3.2 m away, and shrank the 27 m descent.
    origin_enu = at_keys[0] - tum.positions_m[0]
    assert np.linalg.norm(origin_enu) < 1.0
    # Over the first 15 s the track follows GNSS to its scatter (0.7 m rms per axis, 1 m
    # allowed). In the last 2.8 s GNSS accelerates at 1.1-1.3 m/s^2 north and down while the
    # IMU feels 0.1 m/s^2 (noise 0.01): fixes without covariance (type 0, weighed at the 5 m
    # default) give way there, so the final position agrees with GNSS within 3 m, well
    # inside the fixes' assumed 5 m and the fused final's own 2.1 m 1-sigma times 1.5.
    early = (tum.t_ns - t_gnss[0]) < 15e9
    residual = tum.positions_m + origin_enu - at_keys
    assert np.all(np.sqrt(np.mean(residual[early] ** 2, axis=0)) < 1.0)
    final_error_m = np.linalg.norm(np.subtract(entry["final_position_m"], enu[-1] - enu[0]))
    assert final_error_m < 3.0


def _kinematic_bag(folder: Path, start_xy_m: tuple[float, float], minutes: float) -> Path:
    """A kinematic-world bag (the topic contract's odometry, GNSS, tilt and ground truth,
    at devon-2001's rates) of an L-shaped drive at 0.25 m/s from `start_xy_m` in map."""
    from sunsync.datasets.bags import BagWriter
    from sunsync.datasets.scenarios import load_scenario, load_terrain
    from sunsync.datasets.sunlight import Ephemeris
    from sunsync.datasets.sunlight.table import SunTable
    from sunsync.sim.kinematic import KinematicWorld

    sc = load_scenario("devon-2001")
    t0 = sc.mission.start_window_open_ns + 18 * 3_600_000_000_000  # near local noon
    duration_ns = int(minutes * 60e9)
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 2 * duration_ns, step_s=300)
    leg_m = 0.55 * 0.25 * minutes * 60.0
    xy = np.array(start_xy_m) + np.array([[0.0, 0.0], [leg_m, 0.0], [leg_m, leg_m]])
    t = t0 + np.array([0, 1, 2]) * int(leg_m / 0.25 * 1e9)
    rng = np.random.default_rng(5)
    world = KinematicWorld(
        sc, load_terrain(sc).dem, xy, np.array([0.25, 0.25, 0.0]), t, [0.0, np.pi / 2] * 2, sun, rng
    )
    topics = {"/wheel_odom", "/gnss/fix", "/tilt", "/ground_truth/odometry"}
    path = folder / "kinematic"
    with BagWriter(path) as bag:
        for chunk in world.run(t0 + duration_ns, chunk_s=60.0):
            for topic, record in chunk.records:
                if topic in topics:
                    bag.write(topic, record)
    return path


def test_a_kinematic_world_bag_matches_its_ground_truth(scheduler: str, tmp_path: Path) -> None:
    """Kinematic world -> bag -> `bags process` -> metrics, 2.5 km from devon-2001's map
    origin. In ENU at the first fix (sunsync_mission.toml: SE(3) alignment), and in the
    map's own ENU through the topic map's enu_origin (position-and-yaw alignment; the
    fused origin then lies where the truth starts)."""
    bag = _kinematic_bag(tmp_path, (1800.0, -1800.0), minutes=3.0)
    mission = (EXAMPLES / "sunsync_mission.toml").read_text()
    in_map = tmp_path / "in_map.toml"
    in_map.write_text(
        mission.replace(
            'topic = "/gnss/fix"\n',
            'topic = "/gnss/fix"\n'
            "enu_origin = { latitude_deg = 75.36, longitude_deg = -89.68, altitude_m = 200.0 }\n",
        ).replace('align = "se3"', 'align = "posyaw"')
    )
    truth = read_bag_topic(bag, "/ground_truth/odometry")
    for topics, align in ((EXAMPLES / "sunsync_mission.toml", "se3"), (in_map, "posyaw")):
        entry = _run([bag], topics, tmp_path / align, scheduler)["bags"][0]
        assert entry["status"] == "ok", entry["reason"]
        m = entry["metrics"]
        assert m["align"] == align and m["pairs"] >= 200  # of 2 Hz keyframes over 180 s
        # dGPS at 3 cm (1 Hz) and wheel odometry: centimetres, as benchmarks/localization.py
        # measures in-process (the bag and in-process paths fuse the same way)
        assert m["ape"]["rmse"] <= 0.1
    # enu_origin: the fused origin is where the truth starts, in map (3 cm fixes; 0.1 m)
    assert np.linalg.norm(np.subtract(entry["origin_enu_m"], truth.positions_m[0])) < 0.1


@pytest.mark.parametrize("name", ["test_bag_mcap", "test_bag_sqlite3"])
def test_rosbags_test_bags_fail_with_too_little_data(
    name: str, real_bags: dict[str, dict[str, Any]]
) -> None:
    entry = real_bags[name]
    assert entry["status"] == "failed"
    assert "too little data" in entry["reason"]
    assert entry["trajectory"] is None and entry["final_position_m"] is None
    assert not (Path(entry["output_dir"]) / "manifest.json").exists()  # retried next run


def test_truncated_and_corrupt_bags_fail_alone_and_the_exit_code_says_so(
    shared_data: Locate, tmp_path: Path
) -> None:
    good = shared_data("bags", "nav2_turtlebot.mcap")
    data = good.read_bytes()
    truncated = tmp_path / "in" / "truncated.mcap"
    truncated.parent.mkdir()
    truncated.write_bytes(data[: len(data) * 2 // 5])
    corrupt = tmp_path / "in" / "corrupt.bag"
    corrupt.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 64)
    out = tmp_path / "out"
    # its own LocalCluster this time (--workers), as a user runs it
    args = ["bags", "process", str(good), str(tmp_path / "in"), "--topics"]
    args += [str(EXAMPLES / "nav2_turtlebot.toml"), "--out", str(out), "--workers", "2", "--json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    summary = json.loads((out / "summary.json").read_text())
    by_name = {Path(e["path"]).name: e for e in summary["bags"]}
    assert set(by_name) == {"nav2_turtlebot.mcap", "truncated.mcap", "corrupt.bag"}
    assert by_name["nav2_turtlebot.mcap"]["status"] == "ok"
    for name in ("truncated.mcap", "corrupt.bag"):
        assert by_name[name]["status"] == "failed"
        assert name in by_name[name]["reason"]  # the reason names the bag
        assert "corrupt" in by_name[name]["reason"] or "truncated" in by_name[name]["reason"]
    assert summary["ok"] == 1 and summary["failed"] == 2


def test_a_missing_mapped_topic_or_map_fails_that_bag_naming_it(
    shared_data: Locate, scheduler: str, tmp_path: Path
) -> None:
    maps = tmp_path / "maps"  # a folder of maps: nav2_turtlebot.toml but no tilt_laser.toml
    maps.mkdir()
    (maps / "nav2_turtlebot.toml").write_text('[sensors.imu]\ntopic = "/imu/data"\n')
    bags = [shared_data("bags", "nav2_turtlebot.mcap"), shared_data("bags", "tilt_laser.bag")]
    nav2, tilt = _run(bags, maps, tmp_path / "out", scheduler)["bags"]
    assert nav2["status"] == "failed"
    assert "no topic /imu/data" in nav2["reason"] and "nav2_turtlebot.toml" in nav2["reason"]
    assert tilt["status"] == "failed"
    assert "tilt_laser.toml does not exist" in tilt["reason"]


def test_a_rerun_skips_unchanged_bags_and_redoes_changed_ones(
    shared_data: Locate, scheduler: str, tmp_path: Path
) -> None:
    bag = tmp_path / "nav2.mcap"
    shutil.copy(shared_data("bags", "nav2_turtlebot.mcap"), bag)
    topics = tmp_path / "topics.toml"
    topics.write_text((EXAMPLES / "nav2_turtlebot.toml").read_text())
    out = tmp_path / "out"
    first = _run([bag], topics, out, scheduler)["bags"][0]
    assert first["status"] == "ok" and not first["skipped"]
    tum = Path(first["trajectory"])
    stamp = tum.stat().st_mtime_ns

    again = _run([bag], topics, out, scheduler)
    assert again["bags"][0]["skipped"] and again["engine"] is None  # no cluster needed
    assert tum.stat().st_mtime_ns == stamp
    assert again["bags"][0]["final_position_m"] == first["final_position_m"]

    topics.write_text(topics.read_text() + "\n# edited\n")  # a changed map
    assert not _run([bag], topics, out, scheduler)["bags"][0]["skipped"]
    tum.write_text(tum.read_text() + "\n")  # an edited output
    assert not _run([bag], topics, out, scheduler)["bags"][0]["skipped"]
    os.utime(bag, ns=(stamp, stamp + 1_000_000_000))  # a touched bag
    assert not _run([bag], topics, out, scheduler)["bags"][0]["skipped"]
    assert _run([bag], topics, out, scheduler)["bags"][0]["skipped"]


def test_discovery_and_output_names(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "run.bag").write_bytes(b"")
    (tmp_path / "b" / "run").mkdir(parents=True)
    (tmp_path / "b" / "run" / "metadata.yaml").write_text("")
    (tmp_path / "b" / "run" / "run_0.mcap").write_bytes(b"")
    (tmp_path / "b" / "notes.txt").write_text("")
    bags = discover_bags([tmp_path, tmp_path / "a" / "run.bag"])
    assert bags == [tmp_path / "a" / "run.bag", tmp_path / "b" / "run"]  # each once
    assert output_names(bags) == ["run", "run-2"]


def test_help_and_argument_errors(tmp_path: Path) -> None:
    assert runner.invoke(app, ["bags", "process", "--help"]).exit_code == 0
    args = ["bags", "process", str(tmp_path), "--topics", str(EXAMPLES / "tilt_laser.toml")]
    both = runner.invoke(
        app,
        [*args, "--out", str(tmp_path / "o"), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
    )
    assert both.exit_code == 1 and "not both" in both.output
    zero = runner.invoke(app, [*args, "--out", str(tmp_path / "o"), "--workers", "0"])
    assert zero.exit_code == 1 and "at least 1 worker" in zero.output
    empty = runner.invoke(app, [*args, "--out", str(tmp_path / "o")])
    assert empty.exit_code == 1 and "holds no bags" in empty.output
