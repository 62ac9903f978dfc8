"""Fig. 7 kinematics, panel geometry and power equations against the paper's numbers."""

import dataclasses

import numpy as np
import pytest
from sunsync.datasets.rover import (
    BatteryParams,
    LocomotionParams,
    RoverGeometry,
    axle_angle_for_curvature,
    battery_step_wh,
    body_twist,
    integrate_battery_wh,
    locomotion_power_w,
    panel_cos_incidence,
    panel_normal_body,
    robot_curvature_1pm,
    solar_power_w,
    sun_panel_azimuth_rad,
    wheel_speeds_radps,
)

GEOM = RoverGeometry(
    axle_separation_m=2.0,
    track_width_m=1.6,
    wheel_radius_m=0.33,
    max_axle_angle_rad=np.radians(45),
    panel_normal_elevation_rad=np.radians(21),
)


@pytest.mark.parametrize(
    ("radius_m", "axle_rad"),
    [(10.0, 0.198), (7.5, 0.263), (5.0, 0.388), (2.5, 0.718), (-10.0, -0.198), (-2.5, -0.718)],
)
def test_axle_angle_reproduces_table_4(radius_m: float, axle_rad: float) -> None:
    # Table 4 quotes commanded angles to 3 decimals: half a unit in the last place.
    assert axle_angle_for_curvature(1 / radius_m, 2.0) == pytest.approx(axle_rad, abs=5e-4)


def test_fig7_radii_from_the_paper_formulas() -> None:
    """Curvature against Fig. 7 written out literally (R_steer, R_back, R_robot)."""
    L = 2.0
    for theta in np.linspace(0.05, 0.78, 20):
        r_steer = L / np.sin(theta)
        r_back = np.sqrt(r_steer**2 - L**2)
        r_robot = np.sqrt(r_back**2 + (L / 2) ** 2)
        assert robot_curvature_1pm(theta, L) == pytest.approx(1 / r_robot, rel=1e-12)
        assert axle_angle_for_curvature(1 / r_robot, L) == pytest.approx(theta, abs=1e-12)


def test_wheel_speeds_match_fig7_literally() -> None:
    v, L, B, r = 0.3, GEOM.axle_separation_m, GEOM.track_width_m, GEOM.wheel_radius_m
    td, ta = 0.3, 0.25
    rs = lambda t: L / np.sin(t)  # noqa: E731
    rb = lambda t: np.sqrt(rs(t) ** 2 - L**2)  # noqa: E731
    rr = lambda t: np.sqrt(rb(t) ** 2 + (L / 2) ** 2)  # noqa: E731
    rev_s = v / (2 * np.pi * r)
    expected_rev_s = [
        rev_s * (rs(td) - B / 2) / rr(td),
        rev_s * (rs(td) + B / 2) / rr(td),
        rev_s * (rb(ta) - B / 2) / rr(ta),
        rev_s * (rb(ta) + B / 2) / rr(ta),
    ]
    got = wheel_speeds_radps(v, td, ta, GEOM)
    np.testing.assert_allclose(got, 2 * np.pi * np.array(expected_rev_s), rtol=1e-12)


def test_straight_is_exact_and_twist_inverts_wheel_speeds() -> None:
    np.testing.assert_allclose(wheel_speeds_radps(0.25, 0.0, 0.0, GEOM), 0.25 / 0.33)
    rng = np.random.default_rng(7)
    v = rng.uniform(-0.3, 0.3, 50)
    theta = rng.uniform(-0.7, 0.7, 50)
    vx, vy, wz = body_twist(wheel_speeds_radps(v, theta, theta, GEOM), theta, GEOM)
    # base_link moves at v on the circle of radius R_robot about the rear-axle ICR
    np.testing.assert_allclose(np.hypot(vx, vy), np.abs(v), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(wz, v * robot_curvature_1pm(theta, 2.0), rtol=1e-12, atol=1e-15)


def test_panel_normal_and_power_section_2_4() -> None:
    n = panel_normal_body(np.radians(21))
    assert n[0] == 0.0 and n[1] > 0  # 90 deg left of travel
    assert np.degrees(np.arcsin(n[2])) == pytest.approx(21.0)
    # "3.45 m2 of 12.8 % cells ... 220 W given insolation of 500 W/m2" (section 2.4): 220.8 W
    assert solar_power_w(500.0, 3.45, 0.128, 1.0) == pytest.approx(220.8)
    assert solar_power_w(500.0, 3.45, 0.128, -0.5) == 0.0


def test_sun_straight_at_panel_has_unit_incidence_and_zero_pointing_angle() -> None:
    elev = np.radians(21)
    yaw = np.radians(30)
    # the normal points at yaw + 90 deg, 21 deg up
    az = yaw + np.pi / 2
    sun = np.array([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)])
    assert panel_cos_incidence(sun, yaw, 0.0, 0.0, elev) == pytest.approx(1.0)
    assert sun_panel_azimuth_rad(sun, yaw) == pytest.approx(0.0, abs=1e-12)
    # Sun 30 deg toward the direction of travel is "Sun forward": positive (section 3.5)
    fwd = np.array([np.cos(az - 0.5), np.sin(az - 0.5), 0.0])
    assert sun_panel_azimuth_rad(fwd, yaw) == pytest.approx(0.5)


def test_locomotion_power_is_in_the_papers_range() -> None:
    loco = LocomotionParams(cross_slope_coefficient=0.1, drive_efficiency=0.5, idle_drive_w=15.0)
    flat = locomotion_power_w(0.25, 0.0, 0.0, 156.0, 9.81, 0.08, loco)
    climb = locomotion_power_w(0.25, np.radians(10), 0.0, 156.0, 9.81, 0.08, loco)
    # Table 1: 50-200 W locomotion
    assert 50.0 <= flat <= 200.0
    assert flat < climb <= 250.0
    assert locomotion_power_w(0.0, 0.2, 0.1, 156.0, 9.81, 0.08, loco) == 0.0
    # downhill never regenerates below the idle drive load
    assert locomotion_power_w(0.25, -0.3, 0.0, 156.0, 9.81, 0.08, loco) == pytest.approx(15.0)


def test_battery_integration_matches_a_plain_loop() -> None:
    params = BatteryParams(
        capacity_wh=350.0, charge_efficiency=0.9, discharge_efficiency=0.85, reserve_wh=70.0
    )
    rng = np.random.default_rng(3)
    power = rng.normal(0.0, 300.0, 500)
    e, expected = 200.0, []
    for p in power:
        e = battery_step_wh(e, p, 60.0, params)
        expected.append(e)
    np.testing.assert_allclose(
        integrate_battery_wh(200.0, power, 60.0, params), expected, rtol=0, atol=1e-9
    )
    assert max(expected) <= 350.0 and min(expected) >= 0.0
    # charging 100 W for an hour stores 90 Wh; discharging 85 W for an hour removes 100 Wh
    assert battery_step_wh(100.0, 100.0, 3600.0, params) == pytest.approx(190.0)
    assert battery_step_wh(200.0, -85.0, 3600.0, params) == pytest.approx(100.0)
    assert dataclasses.is_dataclass(params)


def test_rotation_broadcasts_scalar_angles_against_arrays() -> None:
    from sunsync.datasets.rover import rotation_map_base

    yaw = np.array([0.0, np.pi / 2])
    r = rotation_map_base(yaw, 0.0, 0.0)
    assert r.shape == (2, 3, 3)
    np.testing.assert_allclose(
        r[1] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12
    )  # yaw 90: x -> north
