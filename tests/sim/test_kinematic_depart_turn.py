"""The kinematic follower leaves a Sun-facing stop by turning on the spot, not by a U-turn
loop (issue 8, devon-2001-long after a 3 h delay: the replan alternated one-step drives
with one-step waits facing the other way; each departure drove a ~11 m loop at the
tightest axle angle, 136 of them, 1.5 km in all, and the late arrivals cut the waits'
charge: home with 302 Wh of 350)."""

import numpy as np
import pytest
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.sim.kinematic import KinematicWorld

STEP_S = 120.0  # TEMPEST's dt_s
EDGE_M = 25.0  # one DEM cell
CYCLES = 4


@pytest.fixture(scope="module")
def setting():  # type: ignore[no-untyped-def]
    sc = load_scenario("devon-2001")
    dem = load_terrain(sc).dem
    t0 = sc.mission.start_window_open_ns + 18 * 3_600_000_000_000
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 7_200_000_000_000, step_s=300)
    return sc, dem, sun, t0


def _sawtooth(t0_ns: int) -> tuple[np.ndarray, ...]:
    """East one cell in one step, then a one-step wait facing west, CYCLES times (the
    last sample ends the last wait): the drive / wait pattern of the devon-2001-long
    replan, grid-aligned, so each wait is a 180 deg turn and each departure another."""
    x = np.repeat(np.arange(CYCLES + 1) * EDGE_M, 2)[1:]  # 0, 25, 25, 50, ..., 100, 100
    xy = np.column_stack([x, np.zeros_like(x)])
    n = len(x)
    speed = np.where(np.arange(n) % 2 == 0, EDGE_M / STEP_S, 0.0)
    speed[-1] = 0.0
    yaw = np.where(speed > 0, 0.0, np.pi)
    t_ns = t0_ns + np.round(np.arange(n) * STEP_S * 1e9).astype(np.int64)
    return xy, speed, t_ns, yaw


def test_leaving_a_wait_that_faced_the_other_way_turns_on_the_spot(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _sawtooth(t0)
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(5))
    for _ in world.run(t0 + 7_000_000_000_000, 600.0):
        pass
    assert world.done
    truth = world.truth
    v = truth.array("speed_mps")  # 1 Hz samples
    planned_m = CYCLES * EDGE_M
    # distance driven (speed > 0; turning on the spot is speed 0): the route's, but for
    # the arrival tolerance (ARRIVAL_M 0.5 m) and the 1 Hz sampling of each start (one
    # second at 0.21 m/s) per drive. Before the fix each of the 3 departures after a wait
    # looped: about 11 m each, 35 m in all
    assert float(v.sum()) < planned_m + CYCLES * 1.0
    # base_link stays near the route: a pivot about the rear axle swings it L/2 = 1 m
    # sideways at most; the loop at R_min 2.5 m swung it about 5 m
    y = np.concatenate(truth.xyz_m)[:, 1]
    assert float(np.abs(y).max()) < 1.5
    # each wait still faces west for most of its step: the 180 deg turn into it takes
    # 31 s at 0.1 rad/s, and a departure's turn out of the previous wait makes the next
    # arrival 31 s late, which leaves about 58 s of each later wait's 120 s
    yaw_t = truth.array("yaw_rad")
    facing_west = np.cos(yaw_t - np.pi) > np.cos(np.radians(10.0))
    assert float(facing_west.sum()) > CYCLES * 50.0
    # and it reaches the last point about on schedule: late by one turn (31 s), plus
    # 1 Hz sampling; a loop cost about 50 s
    t_s = (truth.array("t_ns") - t[0]) / 1e9
    at_end = np.hypot(*(np.concatenate(truth.xyz_m)[:, :2] - xy[-1]).T) < 1.0
    late_s = float(t_s[np.flatnonzero(at_end)[0]]) - (t[-2] - t[0]) / 1e9
    assert late_s < 40.0
