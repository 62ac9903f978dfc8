"""The lunar-south scenario: it loads, its terrain builds, the Sun stays up at the
start over the whole multi-day window, the circuit turns the way the Sun does at the
Moon's south pole, its goals are on passable ground, and the baseline planner runs."""

import numpy as np
import pytest
from sunsync.datasets.bodies import Body
from sunsync.datasets.geodesy import EnuFrame
from sunsync.datasets.scenarios import Scenario, load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris, Site
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import horn_slope_rad
from sunsync.planning.baseline import SAMPLE_S, plan_baseline, slope_cost

NS_PER_S = 1_000_000_000
HOUR_NS = 3600 * NS_PER_S
SYNODIC_DAY_S = 29.530589 * 86400.0  # mean synodic month
# The Sun's angular radius at 1 AU (959.6 arcsec, IAU): with the centre this far up the
# whole disk is above the (astronomical) horizon.
SUN_RADIUS_RAD = np.radians(959.6 / 3600.0)


@pytest.fixture(scope="module")
def lunar() -> Scenario:
    return load_scenario("lunar-south")


@pytest.fixture(scope="module")
def ephemeris() -> Ephemeris:
    return Ephemeris()


def _start_site(sc: Scenario) -> Site:
    """The start point's own latitude and longitude (770 m from the map origin)."""
    x, y = sc.mission.start_xy_m
    s = sc.site
    frame = EnuFrame(s.body, s.latitude_deg, s.longitude_deg, s.elevation_m)
    lat, lon, _ = frame.to_geodetic(np.array([[x, y, 0.0]]))
    return Site(s.body, float(lat[0]), float(lon[0]), s.elevation_m)


def _hourly(sc: Scenario, extra_s: float = 0.0) -> np.ndarray:
    m = sc.mission
    end_ns = m.start_window_open_ns + int((m.start_window_s + extra_s) * NS_PER_S)
    return np.arange(m.start_window_open_ns, end_ns + 1, HOUR_NS, dtype=np.int64)


def _signed_area_m2(sc: Scenario) -> float:
    """Shoelace area of the closed circuit in map ENU: positive is counter-clockwise."""
    xy = np.array([sc.mission.start_xy_m, *sc.mission.goals_xy_m])
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def _sun_turn_rate_radps(sc: Scenario, ephemeris: Ephemeris) -> float:
    """Mean rate of the Sun's direction round the sky over the start window, counter-
    clockwise positive seen from above (the ENU angle, pi/2 minus the compass azimuth)."""
    t = _hourly(sc)
    az = np.unwrap(ephemeris.sun_position(_start_site(sc), t).azimuth_rad)
    return -float(az[-1] - az[0]) / ((t[-1] - t[0]) / NS_PER_S)


def test_scenario_loads_as_described(lunar: Scenario) -> None:
    assert lunar.site.body is Body.MOON
    assert lunar.site.latitude_deg == pytest.approx(-89.5, abs=0.05)
    assert lunar.terrain.kind == "synthetic"
    m = lunar.mission
    goals = np.array([m.start_xy_m, *m.goals_xy_m])
    legs = np.hypot(*np.diff(goals, axis=0).T)
    assert np.allclose(legs, 400.0, atol=30.0)  # goals ~400 m apart, like devon-2001
    assert m.goals_xy_m[-1] == m.start_xy_m  # a closed circuit
    assert m.start_window_s >= 3 * 86400.0  # a multi-day window
    # airless: no atmosphere for the flux model to get wrong, in truth or prediction
    assert lunar.predicted.flux_scale == 1.0 and lunar.true.flux_scale == 1.0
    assert lunar.rover.max_speed_mps == 0.3 and lunar.rover.mass_kg == 156.0
    assert all(p.status in ("sourced", "assumed") and p.note for p in lunar.provenance.values())


def test_terrain_builds_and_covers_the_circuit(lunar: Scenario) -> None:
    terrain = load_terrain(lunar)
    dem = terrain.dem
    assert dem.cell_size_m == 20.0
    assert np.all(np.isfinite(dem.elevation_m)) and not dem.nodata.any()
    assert "1737" in dem.crs_wkt  # the local grid is on the Moon's sphere
    assert terrain.boulders_xyd_m.shape[1] == 3 and len(terrain.boulders_xyd_m) > 0
    # the same seed gives the same terrain, bit for bit
    np.testing.assert_array_equal(load_terrain(lunar).dem.elevation_m, dem.elevation_m)


def test_sun_is_up_at_the_start_over_the_window_and_a_lap(
    lunar: Scenario, ephemeris: Ephemeris
) -> None:
    site = _start_site(lunar)
    window = ephemeris.sun_position(site, _hourly(lunar)).elevation_rad
    assert window.min() > SUN_RADIUS_RAD  # the whole disk is up, every hour of the window
    # ... and until one lap (a synodic day) after the window closes
    lap = ephemeris.sun_position(site, _hourly(lunar, SYNODIC_DAY_S)).elevation_rad
    assert lap.min() > SUN_RADIUS_RAD
    assert np.degrees(lap.max()) < 2.5  # grazing: the Moon's 1.54 deg tilt plus 0.5 deg
    # the panel stands at the Sun's mean elevation (section 2.4's rule), within 0.2 deg
    panel = lunar.rover.geometry.panel_normal_elevation_rad
    assert abs(np.degrees(panel - lap.mean())) < 0.2


def test_circuit_turns_with_the_sun(lunar: Scenario, ephemeris: Ephemeris) -> None:
    rate = _sun_turn_rate_radps(lunar, ephemeris)
    # at the south pole the Sun goes round counter-clockwise, about once a synodic day
    assert rate > 0.0
    assert rate == pytest.approx(2 * np.pi / SYNODIC_DAY_S, rel=0.05)
    assert _signed_area_m2(lunar) > 0.0  # and so does the circuit
    # the same rule gives devon-2001's clockwise circuit under the Arctic Sun
    devon = load_scenario("devon-2001")
    assert _sun_turn_rate_radps(devon, ephemeris) < 0.0
    assert _signed_area_m2(devon) < 0.0


def test_a_sun_synchronous_lap_is_within_the_rovers_speed(
    lunar: Scenario, ephemeris: Ephemeris
) -> None:
    goals = np.array([lunar.mission.start_xy_m, *lunar.mission.goals_xy_m])
    lap_m = float(np.hypot(*np.diff(goals, axis=0).T).sum())
    lap_period_s = 2 * np.pi / _sun_turn_rate_radps(lunar, ephemeris)
    speed_mps = lap_m / lap_period_s
    # even 3x the map distance (section 4.1: actual traverses are 1.1-3.0x longer)
    assert 3.0 * speed_mps < lunar.rover.max_speed_mps
    # and below Table 5's 0.04 km/h for the larger 5 km-radius lunar circuit
    assert speed_mps * 3.6 < 0.04


def test_goals_are_inside_the_dem_on_passable_ground(lunar: Scenario) -> None:
    dem = load_terrain(lunar).dem
    goals = np.array([lunar.mission.start_xy_m, *lunar.mission.goals_xy_m])
    assert np.all(dem.contains(goals[:, 0], goals[:, 1]))
    slope = horn_slope_rad(dem.elevation_m, dem.cell_size_m)
    i, j = dem.cell_of(goals[:, 0], goals[:, 1])
    assert np.all(slope[i, j] < lunar.mission.max_slope_rad)
    assert np.all(np.isfinite(slope_cost(dem, lunar.mission.max_slope_rad)[i, j]))


def test_baseline_plan_runs_over_the_window(lunar: Scenario, ephemeris: Ephemeris) -> None:
    dem = load_terrain(lunar).dem
    m = lunar.mission
    end_ns = m.start_window_open_ns + int((m.start_window_s + 86400.0) * NS_PER_S)
    sun = SunTable.build(ephemeris, lunar.site, m.start_window_open_ns, end_ns, step_s=600)
    plan = plan_baseline(lunar, dem, sun, candidate_step_s=6 * 3600.0)
    window_end_ns = m.start_window_open_ns + m.start_window_s * NS_PER_S
    assert m.start_window_open_ns <= plan.start_ns < window_end_ns
    spacing = lunar.rover.nominal_speed_mps * SAMPLE_S
    np.testing.assert_allclose(plan.xy_m[plan.goal_sample], np.array(m.goals_xy_m), atol=spacing)
    cap = lunar.rover.battery.capacity_wh
    assert np.all((plan.energy_wh >= 0.0) & (plan.energy_wh <= cap))
    assert plan.solar_w.max() > 0.0  # the Sun is up, so the panel sees it some of the time
