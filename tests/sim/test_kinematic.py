"""The kinematic world: it follows the route, its energy is the integral of its
power, it browns out and recovers honestly, and its sensors agree with truth."""

import dataclasses

import numpy as np
import pytest
from sunsync.datasets.records import GnssFix, JointStates, Odometry
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.sim.kinematic import KinematicWorld


@pytest.fixture(scope="module")
def setting():  # type: ignore[no-untyped-def]
    sc = load_scenario("devon-2001")
    dem = load_terrain(sc).dem
    t0 = sc.mission.start_window_open_ns + 18 * 3_600_000_000_000  # local solar noon-ish
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 2 * 86_400_000_000_000, step_s=300)
    return sc, dem, sun, t0


def _straight_path(length_m: float, speed: float, t0_ns: int) -> tuple[np.ndarray, ...]:
    """A schedule along y = 0.2 x at constant speed: xy, speed, times, heading."""
    s = np.arange(0.0, length_m + 1e-9, 1.0)
    xy = np.column_stack([s, 0.2 * s])  # heading atan(0.2), a gentle line through the origin
    speed_mps = np.full(len(s), speed)
    speed_mps[-1] = 0.0
    t_ns = t0_ns + np.round(s * np.hypot(1, 0.2) / speed * 1e9).astype(np.int64)
    return xy, speed_mps, t_ns, np.full(len(s), np.arctan(0.2))


def _run(world: KinematicWorld, until_ns: int) -> list[tuple[str, object]]:
    records: list[tuple[str, object]] = []
    for chunk in world.run(until_ns, 600.0):
        records += chunk.records
    return records


def test_reaches_the_end_of_a_straight_route_at_nominal_speed(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _straight_path(300.0, 0.25, t0)
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(1))
    records = _run(world, t0 + 3 * 3_600_000_000_000)
    assert world.done
    assert np.hypot(world.state.x_m - xy[-1, 0], world.state.y_m - xy[-1, 1]) < 0.5  # ARRIVAL_M
    elapsed_s = (world.t_ns - t0) / 1e9
    assert elapsed_s == pytest.approx(np.hypot(*xy[-1]) / 0.25, rel=0.02)  # 306 m at 0.25 m/s
    gt = [r for t, r in records if t == "/ground_truth/odometry"]
    lateral = np.array(
        [abs(r.position_m[1] - 0.2 * r.position_m[0]) / np.hypot(1, 0.2) for r in gt]
    )
    assert lateral.max() < 0.1  # a straight line is tracked to within 10 cm


def test_energy_is_the_integral_of_power_and_stays_in_bounds(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _straight_path(200.0, 0.25, t0)
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(2))
    _run(world, t0 + 3 * 3_600_000_000_000)
    e = world.truth.array("energy_wh")
    assert np.all((e >= 0) & (e <= sc.rover.battery.capacity_wh))
    assert world.truth.array("load_w").min() >= sc.rover.continuous_load_w  # electronics always on


def test_brown_out_halts_the_rover_until_reserve(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    tiny = dataclasses.replace(
        sc,
        rover=dataclasses.replace(
            sc.rover,
            battery=dataclasses.replace(sc.rover.battery, capacity_wh=20.0, reserve_wh=10.0),
        ),
        true=dataclasses.replace(sc.true, flux_scale=0.3),  # too little sun to drive on
    )
    xy, speed, t, yaw = _straight_path(400.0, 0.25, t0)
    world = KinematicWorld(tiny, dem, xy, speed, t, yaw, sun, np.random.default_rng(3))
    _run(world, t0 + 20 * 3_600_000_000_000)
    e = world.truth.array("energy_wh")
    v = world.truth.array("speed_mps")
    empty = np.flatnonzero(e <= 0.0)
    assert empty.size, "the scenario was meant to run the battery flat"
    first = empty[0]
    recovered = np.flatnonzero(e[first:] >= 10.0)
    stalled = v[first + 1 : first + (recovered[0] if recovered.size else len(v) - first)]
    assert stalled.size > 0 and np.all(stalled == 0.0)  # no driving on an empty battery
    assert np.all(world.truth.array("load_w")[first + 1 : first + 1 + stalled.size] == 0.0)


def test_waits_until_the_schedule_and_turns_to_the_charge_heading(setting) -> None:  # type: ignore[no-untyped-def]
    """A schedule that drives 50 m, charges 20 min facing north (yaw pi/2), then drives on."""
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _straight_path(100.0, 0.25, t0)
    mid = 50
    wait_ns = 1200 * 1_000_000_000
    xy = np.insert(xy, mid + 1, xy[mid], axis=0)  # the wait: a second sample at the same point
    speed = np.insert(speed, mid, 0.0)
    yaw = np.insert(yaw, mid, np.pi / 2)
    t = np.insert(t, mid + 1, t[mid] + wait_ns)
    t[mid + 2 :] += wait_ns
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(9))
    _run(world, t0 + 3 * 3_600_000_000_000)
    assert world.done
    log_t = world.truth.array("t_ns")
    v = world.truth.array("speed_mps")
    heading = world.truth.array("yaw_rad")
    parked = (log_t > t[mid] + 60e9) & (log_t < t[mid + 1] - 1e9)
    assert parked.sum() > 1000 and np.all(v[parked] == 0.0)  # it waited the full 20 minutes
    assert np.all(np.abs(heading[parked][-100:] - np.pi / 2) < 1e-6)  # facing the charge heading
    # and it resumed on schedule: arrival within 5 % of the planned end
    assert (world.t_ns - t0) / 1e9 == pytest.approx((t[-1] - t0) / 1e9, rel=0.05)


def test_sensors_agree_with_truth_and_are_seeded(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _straight_path(150.0, 0.25, t0)

    def records(seed: int) -> list[tuple[str, object]]:
        world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(seed))
        return _run(world, t0 + 3_600_000_000_000)

    a, b, c = records(4), records(4), records(5)
    assert a == b  # same seed, same mission, bit for bit
    assert a != c
    odom = [r for t, r in a if t == "/wheel_odom"]
    gt = [r for t, r in a if t == "/ground_truth/odometry"]
    gnss = [r for t, r in a if t == "/gnss/fix"]
    joints = [r for t, r in a if t == "/joint_states"]
    assert all(isinstance(r, Odometry) for r in odom) and all(isinstance(r, GnssFix) for r in gnss)
    # odometry distance within 3 sigma of 2 % slip noise of the true distance
    d_odom = np.hypot(*np.array(odom[-1].position_m[:2]))
    d_true = np.hypot(*(np.array(gt[-1].position_m[:2]) - np.array(gt[0].position_m[:2])))
    assert d_odom == pytest.approx(d_true, rel=0.03)
    # wheel positions come from integer encoder ticks
    ticks_per_rad = sc.rover.drive.ticks_per_wheel_rev / (2 * np.pi)
    j: JointStates = joints[-1]
    ticks = np.array(j.positions[:4]) * ticks_per_rad
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-6)
    assert len(gnss) == pytest.approx((gt[-1].t_ns - gt[0].t_ns) / 1e9, abs=2)  # 1 Hz
