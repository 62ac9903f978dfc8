"""The pybullet world: the laser against single rays, ground truth that matches
the heightfields, seamless tiles, bounded pybullet state across tiles, collision
counting, and a bag that rosbags reads back with the contract's types, the same
for the same seed."""

from pathlib import Path

import numpy as np
import pybullet as pb
import pytest
import rasterio
from scipy.spatial.transform import Rotation
from sunsync.datasets.bags import BagWriter, read_records
from sunsync.datasets.bags.contract import TOPICS
from sunsync.datasets.records import JointStates
from sunsync.datasets.scenarios import load_scenario
from sunsync.navigation.autonomy import SlidingAutonomy
from sunsync.navigation.health import FaultEvent, fault_rules
from sunsync.navigation.operator import FieldOperator
from sunsync.sim.hyperion import LASER_MOUNT_M
from sunsync.sim.physics_world import PhysicsWorld
from sunsync.sim.tiles import TileSpec, tile_ground, world_rocks

from sunsync.bag_sensors import static_extrinsic
from sunsync.sim_drive import GNSS_ANTENNA_M, DriveLeg, run_drive


@pytest.fixture(scope="module")
def world():  # type: ignore[no-untyped-def]
    w = PhysicsWorld(load_scenario("devon-2001"), 3, tiles=TileSpec(tile_size_m=12.0))
    yield w
    w.close()


def test_rover_stands_on_the_ground(world: PhysicsWorld) -> None:
    s = world.state()
    g = world.heightmap((s.position_m[0], s.position_m[1]), 2.0)
    ground = float(g.elevation_at(s.position_m[0], s.position_m[1]))
    r = world.scenario.rover.geometry.wheel_radius_m
    # base_link is at axle height: a wheel radius above the ground (3 cm: terrain detail, tyre)
    assert abs(s.position_m[2] - ground - r) < 0.03
    assert abs(s.axle_yaw_rad) < np.radians(2.0) and not s.limit_switch


def test_laser_matches_single_rays(world: PhysicsWorld) -> None:
    scan = world.laser_scan()
    p = world.laser
    axle_pos, R = world.link_pose(world.rover.front_axle_link)
    origin = axle_pos + R @ np.asarray(LASER_MOUNT_M)
    R_laser = R @ Rotation.from_euler("y", p.pitch_down_rad).as_matrix()
    for i in range(len(scan.ranges_m)):  # every ray: the scan casts them in stages
        a = scan.angle_min_rad + i * scan.angle_increment_rad
        d = R_laser @ np.array([np.cos(a), np.sin(a), 0.0])
        hit = pb.rayTest(
            (origin + p.range_min_m * d).tolist(),
            (origin + p.range_max_m * d).tolist(),
            physicsClientId=world.client,
        )[0]
        if hit[0] < 0:
            assert np.isinf(scan.ranges_m[i])
        else:
            ref = float(np.linalg.norm(np.array(hit[3]) - origin))
            assert scan.ranges_m[i] == pytest.approx(ref, abs=1e-3)  # float32 storage, 1 mm
    # the beam straight ahead meets the ground a few metres ahead of the mast
    ahead = scan.ranges_m[len(scan.ranges_m) // 2]
    assert 3.0 < ahead < 8.0


def test_heightmap_matches_the_heightfield(world: PhysicsWorld, tmp_path: Path) -> None:
    s = world.state()
    dem = world.export_heightmap(
        str(tmp_path / "truth.tif"), (s.position_m[0] + 4, s.position_m[1]), 3.0
    )
    xx, yy = dem.cell_centres_xy_m()
    rng = np.random.default_rng(0)
    for k in rng.choice(xx.size, 25, replace=False):
        x, y = float(xx.flat[k]), float(yy.flat[k])
        hit = pb.rayTest([x, y, 1e3], [x, y, -1e3], physicsClientId=world.client)[0]
        if world.tiles.tiles and world.rocks.within((x, y), 0.0).size == 0:
            # at a vertex the heightfield's triangles meet the grid value (float, 1 mm)
            assert hit[3][2] == pytest.approx(dem.elevation_m.flat[k], abs=1e-3)
    with rasterio.open(tmp_path / "truth.tif") as src:
        back = src.read(1)[::-1]  # north-up on disk, row 0 south in Dem
    np.testing.assert_allclose(back, dem.elevation_m, atol=1e-3)  # float32 on disk


def test_tiles_share_their_edges(world: PhysicsWorld) -> None:
    a = tile_ground(world.dem, world.tile_spec, world.seed, (10, 3))
    b = tile_ground(world.dem, world.tile_spec, world.seed, (11, 3))
    c = tile_ground(world.dem, world.tile_spec, world.seed, (10, 4))
    np.testing.assert_array_equal(a.elevation_m[:, -1], b.elevation_m[:, 0])
    np.testing.assert_array_equal(a.elevation_m[-1, :], c.elevation_m[0, :])


def test_world_rocks_are_the_rocks_the_world_loads(world: PhysicsWorld) -> None:
    tm = world.tiles
    x, y = world.state().position_m[:2]
    n = world.tile_spec.cells_per_tile * world.tile_spec.cell_size_m
    kx, ky = tm.key_of(x, y)
    # a rectangle over parts of the 3 x 3 loaded tiles, corners inside the outer ones
    origin, size = ((kx - 0.5) * n, (ky - 0.7) * n), (2.2 * n, 2.4 * n)
    start = (float(x), float(y))
    got = world_rocks(world.dem, world.tile_spec, world.seed, origin, size, start, 3.0)
    loaded = tm.loaded_rocks()
    c = loaded.centres_m
    inside = (c[:, 0] >= origin[0]) & (c[:, 0] < origin[0] + size[0])
    inside &= (c[:, 1] >= origin[1]) & (c[:, 1] < origin[1] + size[1])
    want = loaded.subset(np.flatnonzero(inside))
    assert len(got) == len(want) > 100
    order = np.lexsort(got.centres_m[:, :2].T), np.lexsort(want.centres_m[:, :2].T)
    np.testing.assert_array_equal(got.centres_m[order[0]], want.centres_m[order[1]])
    np.testing.assert_array_equal(got.heights_m[order[0]], want.heights_m[order[1]])


def test_tiles_reload_identically_and_pybullet_state_is_bounded(world: PhysicsWorld) -> None:
    tm = world.tiles
    x, y = world.state().position_m[:2]
    key = tm.key_of(x, y)
    before = tm.tiles[key].rocks.centres_m.copy()
    counts = []
    for _ in range(2):
        for dx in (40.0, 80.0, 0.0):  # away (every tile dropped) and back
            tm.update(x + dx, y)
        counts.append(pb.getNumBodies(physicsClientId=world.client))
    np.testing.assert_array_equal(tm.tiles[key].rocks.centres_m, before)
    assert tm.drops >= 36 and len(tm.tiles) == 9
    # heightfields are pooled and rock bodies reused from free lists: going over the
    # same ground again creates nothing (no shape or body per visit)
    assert counts[1] == counts[0]


def test_body_contact_with_terrain_is_a_collision() -> None:
    with PhysicsWorld(load_scenario("devon-2001"), 4) as w:
        assert w.collision_count == 0
        # press the body into the ground: a non-wheel contact with terrain
        com, q = pb.getBasePositionAndOrientation(w.rover.body_id, physicsClientId=w.client)
        pb.resetBasePositionAndOrientation(
            w.rover.body_id, [com[0], com[1], com[2] - 0.4], q, physicsClientId=w.client
        )
        w.step(0.08)
        contacts = w.take_collisions()
        assert w.collision_count >= 1 and contacts
        assert {c.body_a for c in contacts} & {"base_link", "front_axle"}
        assert all(c.body_b == "terrain" for c in contacts)


def test_the_field_operators_wheel_turn_brings_the_axle_off_its_stop() -> None:
    """Section 3.3's axle on its limit switch, swung back by the front wheels turning
    opposite ways (navigation.operator.FieldOperator), without driving the rover."""
    sc = load_scenario("devon-2001")
    with PhysicsWorld(sc, 4, tiles=TileSpec(tile_size_m=12.0)) as w:
        pb.resetJointState(
            w.rover.body_id, w.rover.axle_yaw_joint, np.radians(45.0), physicsClientId=w.client
        )
        w.set_wheel_speeds(np.zeros(4))
        w.step(0.2)
        s0 = w.state()
        assert s0.limit_switch  # on the stop
        operator = FieldOperator(sc.rover.geometry)
        autonomy = SlidingAutonomy(0)
        rule = next(r for r in fault_rules(100.0, 0.35, 900.0, 35.0) if r.fault == "axle_limit")
        autonomy.on_fault(FaultEvent(s0.t_ns, rule, True))
        seen = [("/joint_states", _axle_joints(s0.axle_yaw_rad))]
        operator.poll(s0.t_ns, seen, autonomy)
        due = operator.next_ns()
        assert due is not None
        (turn,) = operator.poll(due, seen, autonomy)
        assert turn.wheel_speeds_radps is not None
        w.set_wheel_speeds(np.array(turn.wheel_speeds_radps))
        turned_s = 0.0
        while abs(w.state().axle_yaw_rad) > operator.cfg.centred_rad:
            w.step(0.04)
            turned_s += 0.04
            assert turned_s < operator.cfg.turn_timeout_s
        s = w.state()
        assert not s.limit_switch
        # ~40 deg at the 0.1 m/s rim speed: ~6 s (7 deg/s on the 1.6 m track, plus slip)
        assert turned_s < 10.0
        # the axle turns about its pivot: the body stays put (5 cm, 2 deg: tyre scrub)
        assert np.hypot(*(s.position_m[:2] - s0.position_m[:2])) < 0.05
        assert abs(np.degrees(s.rpy_rad[2] - s0.rpy_rad[2])) < 2.0
        assert w.collision_count == 0


def _axle_joints(axle_rad: float) -> JointStates:
    return JointStates(0, (), (0.0, 0.0, 0.0, 0.0, axle_rad, 0.0), (), ())


def _drive_bag(path: Path) -> list[tuple[str, int, object]]:
    sc = load_scenario("devon-2001")
    with BagWriter(path) as bag:
        run_drive(sc, [DriveLeg(5.0, 0.3, 4.0)], 21, bag=bag)
    return list(read_records(path))


def test_bag_round_trip_and_determinism(tmp_path: Path) -> None:
    a = _drive_bag(tmp_path / "a")
    b = _drive_bag(tmp_path / "b")
    topics = {t for t, _, _ in a}
    for needed in (
        "/tf",
        "/tf_static",
        "/joint_states",
        "/gnss/fix",
        "/scan",
        "/imu/data",
        "/ground_truth/odometry",
        "/ground_truth/rocks",
        "/clock",
    ):
        assert needed in topics
    for topic, _, rec in a:  # decoded to the contract's record types
        assert type(rec) is TOPICS[topic].record_type
    assert len(a) == len(b)
    for (ta, sa, ra), (tb, sb, rb) in zip(a, b, strict=True):
        assert (ta, sa) == (tb, sb)
        assert ra == rb  # bit for bit: same seed, same world


def test_the_bags_tf_static_places_the_antenna_and_the_cameras(tmp_path: Path) -> None:
    """A bag's fusion (`sunsync bags process`) finds the dGPS antenna's lever arm in
    /tf_static; without it every degree of tilt moved the fused base 2.8 cm."""
    records = _drive_bag(tmp_path / "a")
    static = [rec for topic, _, rec in records if topic == "/tf_static"]
    fix = next(rec for topic, _, rec in records if topic == "/gnss/fix")
    antenna = static_extrinsic("base_link", fix.frame_id, static)  # type: ignore[attr-defined]
    assert antenna is not None
    np.testing.assert_allclose(antenna.xyz_m, GNSS_ANTENNA_M, atol=1e-12)
    children = {tf.child_frame_id for msg in static for tf in msg.transforms}  # type: ignore[attr-defined]
    assert {"laser", "stereo_left_optical", "stereo_right_optical"} <= children


def test_fast_rotation_helpers_match_scipy() -> None:
    from sunsync.sim.physics_world import _quat_rotate, rpy_from_quat_xyzw

    rng = np.random.default_rng(1)
    for q in Rotation.random(50, random_state=2):
        x, y, z, w = q.as_quat()
        v = rng.normal(size=3)
        np.testing.assert_allclose(_quat_rotate(x, y, z, w, v), q.apply(v), atol=1e-12)
        yaw, pitch, roll = q.as_euler("ZYX")
        np.testing.assert_allclose(rpy_from_quat_xyzw(x, y, z, w), [roll, pitch, yaw], atol=1e-9)
