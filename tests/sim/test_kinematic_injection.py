"""The kinematic world applies the injection timeline: a delay holds the rover in
place (the schedule runs on without it), a fault changes the records of exactly its
window, and a new schedule (a replan) is followed from where the rover is."""

import numpy as np
import pytest
from sunsync.datasets.injection import Delay, Fault, FaultKind, Timeline
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.sim.kinematic import KinematicWorld

NS = 1_000_000_000


@pytest.fixture(scope="module")
def setting():  # type: ignore[no-untyped-def]
    sc = load_scenario("devon-2001")
    dem = load_terrain(sc).dem
    t0 = sc.mission.start_window_open_ns + 18 * 3600 * NS
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 3 * 3600 * NS, step_s=60)
    return sc, dem, sun, t0


def _route(t0: int, length_m: float = 100.0):  # type: ignore[no-untyped-def]
    s = np.arange(0.0, length_m + 1e-9, 1.0)
    xy = np.column_stack([s, np.zeros_like(s)])
    speed = np.full(len(s), 0.25)
    speed[-1] = 0.0
    return xy, speed, t0 + np.round(s / 0.25 * NS).astype(np.int64), np.zeros(len(s))


def _drive(world: KinematicWorld, until_ns: int) -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = []
    for chunk in world.run(until_ns, 60.0):
        out += chunk.records
    return out


def test_delay_holds_the_rover_in_place_and_it_arrives_that_much_later(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _route(t0)
    tl = Timeline(delays=(Delay(100.0, 300.0),))
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(1), timeline=tl)
    _drive(world, t0 + 3600 * NS)
    assert world.done
    tt = (world.truth.array("t_ns") - t0) / 1e9
    v = world.truth.array("speed_mps")
    x = np.concatenate(world.truth.xyz_m)[:, 0]
    held = (tt > 100.5) & (tt < 399.5)
    assert np.all(v[held] == 0.0)
    assert np.ptp(x[held]) < 1e-9  # not a millimetre of motion while held
    assert (world.t_ns - t0) / 1e9 == pytest.approx(400.0 + 300.0, abs=5.0)  # 100 m + 300 s


def test_gps_dropout_removes_fixes_only_inside_its_window(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _route(t0)
    tl = Timeline(faults=(Fault(FaultKind.GPS_DROPOUT, 50.0, 20.0),))
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(2), timeline=tl)
    fixes = [(r.t_ns - t0) / 1e9 for k, r in _drive(world, t0 + 600 * NS) if k == "/gnss/fix"]  # type: ignore[attr-defined]
    gap = [f for f in fixes if 50.0 < f <= 70.0]
    assert gap == []  # the window (50, 70] s holds no fix; fixes on either side
    assert 50.0 in fixes and 71.0 in fixes


def test_follow_switches_to_a_new_schedule_from_the_current_pose(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _route(t0)
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(3))
    world.step(120.0)  # 30 m along
    here = np.array([world.state.x_m, world.state.y_m])
    new_xy = np.array([here, here + np.array([0.0, 40.0])])  # turn left, 40 m north
    world.follow(new_xy, np.array([0.25, 0.0]), np.array([world.t_ns, world.t_ns + 160 * NS]),
                 np.array([np.pi / 2, np.pi / 2]))  # fmt: skip
    _drive(world, world.t_ns + 1200 * NS)
    assert world.done
    assert np.hypot(world.state.x_m - new_xy[1, 0], world.state.y_m - new_xy[1, 1]) < 3.0
