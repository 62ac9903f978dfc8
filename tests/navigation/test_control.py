"""The steering controller (Fig. 6): Fig. 7's wheel speeds, front from the desired
axle angle, rear from the actual, and the proportional term on the front pair."""

import numpy as np
import pytest
from sunsync.datasets.scenarios import load_scenario
from sunsync.navigation.control import SteeringCommand, SteeringController


@pytest.fixture(scope="module")
def controller() -> SteeringController:
    return SteeringController(load_scenario("devon-2001").rover.geometry)


def _fig7_reference(v: float, theta_d: float, theta_a: float, L: float, B: float, r: float):
    """Fig. 7 written out with its radii (slow, obvious): wheel rad/s FL FR RL RR."""

    def radii(theta: float) -> tuple[float, float, float]:
        r_steer = L / np.sin(theta)
        r_back = np.sqrt(r_steer**2 - L**2) * np.sign(theta)
        r_robot = np.sqrt(r_back**2 + (L / 2) ** 2) * np.sign(theta)
        return r_steer, r_back, r_robot

    rs_d, _, rr_d = radii(theta_d)
    _, rb_a, rr_a = radii(theta_a)
    omega_d, omega_a = v / rr_d, v / rr_a  # yaw rates of the two arcs
    return (
        np.array(
            [
                omega_d * (rs_d - B / 2),
                omega_d * (rs_d + B / 2),
                omega_a * (rb_a - B / 2),
                omega_a * (rb_a + B / 2),
            ]
        )
        / r
    )


def test_table4_axle_angles(controller: SteeringController) -> None:
    # Table 4: 10 m -> 0.198 rad, 7.5 m -> 0.263, 5 m -> 0.388, 2.5 m -> 0.718 (printed to 1 mrad)
    for radius, theta in ((10.0, 0.198), (7.5, 0.263), (5.0, 0.388), (2.5, 0.718)):
        assert controller.desired_axle_angle_rad(radius) == pytest.approx(theta, abs=1.5e-3)
        assert controller.desired_axle_angle_rad(-radius) == pytest.approx(-theta, abs=1.5e-3)
    assert controller.desired_axle_angle_rad(np.inf) == 0.0


def test_settled_axle_gives_fig7_speeds(controller: SteeringController) -> None:
    g = controller.geometry
    for radius in (2.5, -5.0, 10.0, -20.0):
        theta = controller.desired_axle_angle_rad(radius)
        got = controller.wheel_speeds_radps(SteeringCommand(radius, 0.3), theta)
        ref = _fig7_reference(
            0.3, theta, theta, g.axle_separation_m, g.track_width_m, g.wheel_radius_m
        )
        np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_rear_from_actual_front_from_desired_plus_delta(controller: SteeringController) -> None:
    g = controller.geometry
    theta_d = controller.desired_axle_angle_rad(5.0)
    theta_a = 0.2
    got = controller.wheel_speeds_radps(SteeringCommand(5.0, 0.3), theta_a)
    ref = _fig7_reference(
        0.3, theta_d, theta_a, g.axle_separation_m, g.track_width_m, g.wheel_radius_m
    )
    delta = controller.gain_radps_per_rad * (theta_d - theta_a)
    np.testing.assert_allclose(got[2:], ref[2:], rtol=1e-12)  # rear: actual angle
    # front: desired angle, delta added to the outer (right, on a left arc), taken from the inner
    np.testing.assert_allclose(got[:2], ref[:2] + np.array([-delta, delta]), rtol=1e-12)


def test_straight_with_zero_axle_drives_all_wheels_alike(controller: SteeringController) -> None:
    w = controller.wheel_speeds_radps(SteeringCommand(np.inf, 0.25), 0.0)
    np.testing.assert_allclose(w, 0.25 / controller.geometry.wheel_radius_m, rtol=1e-12)
    # an axle knocked right on a straight command is pushed back left: right front faster
    w = controller.wheel_speeds_radps(SteeringCommand(np.inf, 0.25), -0.05)
    assert w[1] > w[0]


def test_reversing_takes_the_reverse_gain(controller: SteeringController) -> None:
    # the same axle error backwards: the proportional term with the reverse gain
    theta_a = 0.2
    fwd = controller.wheel_speeds_radps(SteeringCommand(np.inf, 0.15), theta_a)
    back = controller.wheel_speeds_radps(SteeringCommand(np.inf, -0.15), theta_a)
    ref_fwd = controller.wheel_speeds_radps(SteeringCommand(np.inf, 0.15), 0.0)
    ref_back = controller.wheel_speeds_radps(SteeringCommand(np.inf, -0.15), 0.0)
    # the rear wheels follow the actual angle either way; only the fronts carry delta
    d_fwd = (fwd - ref_fwd)[:2] - (fwd - ref_fwd)[:2].mean()
    d_back = (back - ref_back)[:2] - (back - ref_back)[:2].mean()
    assert controller.reverse_gain_radps_per_rad > controller.gain_radps_per_rad
    np.testing.assert_allclose(
        d_fwd, controller.gain_radps_per_rad * theta_a * np.array([1, -1]), atol=1e-3
    )
    np.testing.assert_allclose(
        d_back, controller.reverse_gain_radps_per_rad * theta_a * np.array([1, -1]), atol=1e-3
    )
