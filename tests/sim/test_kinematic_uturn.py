"""The kinematic follower turns back along a route that doubles back after a charge
(issue 7: with an injected delay on devon-2001 a replan charged facing east, then drove
west along the same DEM row; pure pursuit saw its target exactly behind, steered
straight and drove off the DEM)."""

import numpy as np
import pytest
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.sim.kinematic import KinematicWorld

SPEED_MPS = 0.25


@pytest.fixture(scope="module")
def setting():  # type: ignore[no-untyped-def]
    sc = load_scenario("devon-2001")
    dem = load_terrain(sc).dem
    t0 = sc.mission.start_window_open_ns + 18 * 3_600_000_000_000  # local solar noon-ish
    sun = SunTable.build(Ephemeris(), sc.site, t0, t0 + 86_400_000_000_000, step_s=300)
    return sc, dem, sun, t0


def _out_and_back(t0_ns: int) -> tuple[np.ndarray, ...]:
    """East 30 m along y = 0, a 10 min charge facing east, then 30 m back west: the
    geometry of the devon-2001 replan (grid-aligned, so the target is exactly behind)."""
    out_x = np.arange(0.0, 30.0 + 1e-9, 1.0)
    back_x = out_x[::-1]  # starts at the charge point when the charge ends
    x = np.concatenate([out_x, back_x])
    xy = np.column_stack([x, np.zeros_like(x)])
    n_out = len(out_x)
    speed = np.full(len(x), SPEED_MPS)
    speed[n_out - 1] = 0.0  # the charge: from the last outbound sample to the next
    speed[-1] = 0.0
    yaw = np.concatenate([np.zeros(n_out), np.full(len(back_x), np.pi)])
    charged_s = 30.0 / SPEED_MPS + 600.0
    t_s = np.concatenate([out_x / SPEED_MPS, charged_s + (30.0 - back_x) / SPEED_MPS])
    t_ns = t0_ns + np.round(t_s * 1e9).astype(np.int64)
    return xy, speed, t_ns, yaw


def test_route_doubling_back_behind_the_rover_is_followed_home(setting) -> None:  # type: ignore[no-untyped-def]
    sc, dem, sun, t0 = setting
    xy, speed, t, yaw = _out_and_back(t0)
    world = KinematicWorld(sc, dem, xy, speed, t, yaw, sun, np.random.default_rng(7))
    for _ in world.run(t0 + 2 * 3_600_000_000_000, 600.0):
        pass
    assert world.done  # before the fix: driving east for the whole two hours
    assert np.hypot(world.state.x_m - xy[-1, 0], world.state.y_m - xy[-1, 1]) < 3.0  # PASS_M
    x = np.concatenate(world.truth.xyz_m)[:, 0]
    # the U-turn at the tightest axle angle swings about 2 R_min (R_min 2.5 m) past the
    # turn point at most; allow twice that for the axle's 3.3 s lag
    assert x.max() < 30.0 + 10.0
    # and it is home about on schedule: the turn costs well under two minutes
    assert (world.t_ns - t[-1]) / 1e9 < 120.0
