"""Power-system truth: 220 W at 500 W/m^2, shadows cut the direct beam, torque x speed
loads the drives, and each bus integrates its own balance."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sunsync.datasets.bodies import Body
from sunsync.datasets.records import BatteryState, PowerTelemetry
from sunsync.datasets.scenarios import Scenario, load_scenario
from sunsync.datasets.sunlight.table import SunTable
from sunsync.datasets.terrain import Dem, local_crs
from sunsync.sim.power_truth import PowerSeries, PowerTruth, drive_power_w
from sunsync.sim.raycast import WorldScene

T0 = 995_500_800 * 1_000_000_000


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario("devon-2001")


def _sun_table(sun_enu: np.ndarray, dni_w_m2: float) -> SunTable:
    """A fixed Sun with no diffuse light, over two hours."""
    t = T0 + np.arange(3, dtype=np.int64) * 3_600_000_000_000
    s = np.tile(sun_enu / np.linalg.norm(sun_enu), (3, 1))
    return SunTable(t, s, np.full(3, dni_w_m2), np.zeros(3))


def _facing_pose(sun_enu: np.ndarray, elevation_rad: float) -> np.ndarray:
    """Yaw that puts the panel normal (90 deg left of travel) under the Sun's azimuth;
    with the Sun at the panel's elevation the incidence is normal."""
    yaw = np.arctan2(sun_enu[1], sun_enu[0]) - np.pi / 2
    return Rotation.from_euler("ZYX", [yaw, 0.0, 0.0]).as_quat(scalar_first=True)


def _flat_scene(obstacles: tuple[tuple[np.ndarray, np.ndarray], ...] = ()) -> WorldScene:
    n = 81
    dem = Dem(
        np.zeros((n, n)),
        0.5,
        (-20.0, -20.0),
        local_crs(Body.EARTH, 75.0, -89.0).to_wkt(),
        np.zeros((n, n), bool),
    )
    return WorldScene.build(dem, list(obstacles))


def _wall(x0: float, y0: float, x1: float, y1: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box from z = 0 to z1."""
    v = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (0.0, z1)])
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return v, np.array([t for a, b, c, d in faces for t in ((a, b, c), (a, c, d))])


def _run(
    sc: Scenario,
    sun_enu: np.ndarray,
    scene: WorldScene | None,
    n: int = 61,
    effort: float = 0.0,
    speed: float = 0.0,
    dni: float = 500.0,
) -> tuple[PowerTruth, PowerSeries]:
    """`dni` is the true flux on a surface facing the Sun (the model's times flux_scale)."""
    elev = sc.rover.geometry.panel_normal_elevation_rad
    truth = PowerTruth(sc, _sun_table(sun_enu, dni / sc.true.flux_scale), T0)
    t = T0 + np.arange(1, n + 1, dtype=np.int64) * 1_000_000_000
    q = np.tile(_facing_pose(sun_enu, elev), (n, 1))
    series = truth.step(
        t,
        np.tile([0.0, 0.0, 0.33], (n, 1)),
        q,
        np.full((n, 4), effort),
        np.full((n, 4), speed),
        scene,
    )
    return truth, series


def test_220_w_at_500_w_m2_normal_incidence_and_zero_in_shadow(scenario: Scenario) -> None:
    elev = scenario.rover.geometry.panel_normal_elevation_rad
    az = np.deg2rad(30.0)
    sun = np.array([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)])
    _, lit = _run(scenario, sun, _flat_scene())
    # section 2.4: 3.45 m^2 x 12.8 % x 500 W/m^2 = 220.8 W, split over the two arrays
    assert lit.array_w.sum(axis=1) == pytest.approx(np.full(61, 3.45 * 0.128 * 500.0), rel=1e-9)
    assert lit.mppt_w[0].sum() == pytest.approx(220.8 * scenario.true.power_conversion_efficiency)
    # a 3 m block, 6 m tall, centred 4 m toward the Sun (its near corner 2 m away, the
    # rover outside it) shadows both arrays entirely: no direct power at all
    c = sun[:2] / np.linalg.norm(sun[:2]) * 4.0
    wall = _wall(c[0] - 1.5, c[1] - 1.5, c[0] + 1.5, c[1] + 1.5, 6.0)
    assert not (c[0] - 1.5 < 0.0 < c[0] + 1.5 and c[1] - 1.5 < 0.0 < c[1] + 1.5)
    _, dark = _run(scenario, sun, _flat_scene((wall,)))
    assert np.all(dark.lit_fraction == 0.0)
    assert np.all(dark.array_w == 0.0)  # no diffuse in this Sun table


def test_a_low_wall_shadows_one_array_only(scenario: Scenario) -> None:
    """Sun due north over the panel; a wall to the north-east covers array A (ahead,
    +x of base_link) and leaves array B (behind) lit, so bus A alone loses input."""
    elev = scenario.rover.geometry.panel_normal_elevation_rad
    sun = np.array([0.0, np.cos(elev), np.sin(elev)])  # yaw 0: travel east, normal north
    wall = _wall(0.05, 2.0, 3.0, 2.5, 3.0)  # x > 0 only: shades the front array
    _, s = _run(scenario, sun, _flat_scene((wall,)))
    assert s.lit_fraction[0, 0] == 0.0 and s.lit_fraction[0, 1] == 1.0
    assert s.array_w[0, 0] == 0.0 and s.array_w[0, 1] == pytest.approx(110.4, rel=1e-9)
    assert s.energy_wh[-1, 0] < s.energy_wh[-1, 1]


def test_drive_load_is_torque_times_speed_and_buses_integrate_it(scenario: Scenario) -> None:
    sun = np.array([0.0, -0.5, -0.2])  # below the horizon: no input
    truth, s = _run(scenario, sun, None, n=3600, effort=20.0, speed=0.9, dni=0.0)
    loco = scenario.rover.locomotion
    wheel_w = 20.0 * 0.9 / loco.drive_efficiency
    assert drive_power_w(np.array([20.0, -5.0]), np.array([0.9, 0.9]), 0.5).tolist() == [36.0, 0.0]
    assert s.locomotion_w[0] == pytest.approx(4 * wheel_w + loco.idle_drive_w)
    # one hour: each bus loses (its drive + half the idle and main bus) / discharge efficiency
    per_bus_w = 2 * wheel_w + (loco.idle_drive_w + scenario.rover.continuous_load_w) / 2
    eta = scenario.rover.battery.discharge_efficiency
    half = scenario.rover.battery.capacity_wh / 2
    expected = max(half - per_bus_w / eta, 0.0)
    assert s.energy_wh[-1] == pytest.approx([expected, expected], abs=1e-6)
    recs = truth.records(s)
    buses = [r for _, r in recs if isinstance(r, BatteryState)]
    tele = [r for _, r in recs if isinstance(r, PowerTelemetry)]
    assert len(buses) == 2 * 3600 and len(tele) == 3600
    assert {b.bus for b in buses} == {"bus_a", "bus_b"}
    assert tele[0].load_w == pytest.approx(s.load_w[0])
    assert buses[0].current_a < 0.0  # discharging (ROS sign)
