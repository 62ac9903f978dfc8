"""The comm link: it drops behind a ridge, beyond its range, during scripted outages,
and over the curve of the Earth; it agrees with a slow reference profile check."""

import numpy as np
import pytest
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import SensorConfigError
from sunsync.datasets.records import LinkState
from sunsync.datasets.scenarios import load_scenario
from sunsync.datasets.terrain import Dem, local_crs
from sunsync.sim.comm import CommLink, CommLinkConfig, line_of_sight

T0 = 995_500_800 * 1_000_000_000
CRS = local_crs(Body.EARTH, 75.36, -89.68).to_wkt()


def _ridge_dem(height_m: float = 20.0) -> Dem:
    """Flat 10 m cells, 4 km square, with a north-south ridge at x = 500 m."""
    n = 401
    xs = -2000.0 + 10.0 * np.arange(n)
    z = np.tile(height_m * np.exp(-(((xs - 500.0) / 30.0) ** 2)), (n, 1))
    return Dem(z, 10.0, (-2000.0, -2000.0), CRS, np.zeros((n, n), bool))


def _positions(xs: np.ndarray) -> np.ndarray:
    return np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])


def test_link_drops_behind_a_ridge_and_beyond_range() -> None:
    dem = _ridge_dem()
    link = CommLink(CommLinkConfig(base_xy_m=(0.0, 0.0), range_m=1500.0), dem, Body.EARTH)
    xs = np.array([100.0, 400.0, 450.0, 600.0, 1000.0, -1400.0, -1600.0])
    up = link.up(np.full(len(xs), T0), _positions(xs))
    # in front of the 20 m ridge: up; behind it (x > 500): down; west: up until 1.5 km
    assert up.tolist() == [True, True, True, False, False, True, False]


def test_scripted_outages_and_rate() -> None:
    dem = _ridge_dem(0.0)
    outage = (T0 + 10 * 10**9, T0 + 15 * 10**9)
    link = CommLink(CommLinkConfig((0.0, 0.0), outages_ns=(outage,)), dem, Body.EARTH)
    t = T0 + np.arange(0, 30 * 10**9 + 1, 10**8, dtype=np.int64)  # 10 Hz poses for 30 s
    pos = _positions(np.linspace(0.0, 9.0, len(t)))
    recs = link.records(t[:150], pos[:150]) + link.records(t[150:], pos[150:])
    states = [r for _, r in recs]
    assert all(isinstance(r, LinkState) for r in states)
    assert [r.t_ns for r in states] == [T0 + k * 10**9 for k in range(31)]  # 1 Hz, no repeats
    down = [r.t_ns for r in states if not r.up]
    assert down == [T0 + k * 10**9 for k in range(10, 15)]


def test_the_curve_of_the_earth_hides_a_low_antenna_far_away() -> None:
    """Flat ground: two 1.5 m and 3 m antennas see each other to about
    sqrt(2 k R) (sqrt(1.5) + sqrt(3)) = 12.2 km with k = 4/3."""
    n = 61
    dem = Dem(np.zeros((n, n)), 500.0, (-15000.0, -15000.0), CRS, np.zeros((n, n), bool))
    link = CommLink(CommLinkConfig((0.0, 0.0), range_m=1e6), dem, Body.EARTH)
    horizon = np.sqrt(2 * 4 / 3 * 6_371_008.8) * (np.sqrt(1.5) + np.sqrt(3.0))
    up = link.up(np.full(2, T0), _positions(np.array([0.97, 1.03]) * horizon))
    assert up.tolist() == [True, False]  # 3 % either side of the radio horizon


def test_line_of_sight_matches_a_slow_reference_on_random_terrain() -> None:
    rng = np.random.default_rng(11)
    n = 41
    dem = Dem(rng.uniform(0, 8, (n, n)), 25.0, (-500.0, -500.0), CRS, np.zeros((n, n), bool))
    a = np.array([0.0, 0.0, 12.0])
    b = np.column_stack([rng.uniform(-450, 450, (60, 2)), rng.uniform(0, 14, 60)])
    fast = line_of_sight(dem, a, b, 8.5e6)

    def slow(p: np.ndarray) -> bool:  # one sample at a time, same half-cell spacing
        n_s = max(int(np.ceil(np.abs(np.hypot(*(b[:, :2] - a[:2]).T)).max() / 12.5)), 2)
        d = np.hypot(*(p[:2] - a[:2]))
        for k in range(1, n_s):
            s = k / n_s
            q = a + s * (p - a)
            z = float(dem.elevation_at(q[0], q[1]))
            if np.isfinite(z) and z + s * d * (1 - s) * d / (2 * 8.5e6) > q[2]:
                return False
        return True

    assert fast.tolist() == [slow(p) for p in b]
    assert 5 < fast.sum() < 55  # the case mixes blocked and clear rays


def test_the_default_base_is_the_mission_start() -> None:
    sc = load_scenario("devon-2001")
    cfg = CommLinkConfig.at_start(sc, range_m=2000.0)
    assert cfg.base_xy_m == sc.mission.start_xy_m and cfg.range_m == 2000.0


def test_a_base_off_the_dem_is_refused() -> None:
    with pytest.raises(SensorConfigError, match="off the DEM"):
        CommLink(CommLinkConfig((1e5, 0.0)), _ridge_dem(), Body.EARTH)
