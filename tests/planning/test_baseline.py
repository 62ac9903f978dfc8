"""Baseline planner: the route visits every goal in order, on passable ground,
without jumps, and the schedule and predicted energy are consistent."""

import dataclasses

import numpy as np
import pytest
from sunsync.datasets.errors import InfeasiblePlan
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.datasets.sunlight import Ephemeris
from sunsync.datasets.sunlight.table import SunTable
from sunsync.planning.baseline import SAMPLE_S, plan_baseline, route_xy_m, slope_cost


@pytest.fixture(scope="module")
def devon():  # type: ignore[no-untyped-def]
    sc = load_scenario("devon-2001")
    dem = load_terrain(sc).dem
    m = sc.mission
    sun = SunTable.build(
        Ephemeris(),
        sc.site,
        m.start_window_open_ns,
        m.start_window_open_ns + int((m.start_window_s + 86400) * 1e9),
        step_s=300,
    )
    return sc, dem, sun, plan_baseline(sc, dem, sun)


def test_route_visits_goals_in_order_without_jumps(devon) -> None:  # type: ignore[no-untyped-def]
    sc, _dem, _, plan = devon
    goals = np.array(sc.mission.goals_xy_m)
    # each goal is on the route at its scheduled sample, within one sample spacing
    spacing = sc.rover.nominal_speed_mps * SAMPLE_S
    np.testing.assert_allclose(plan.xy_m[plan.goal_sample], goals, atol=spacing)
    assert np.all(np.diff(plan.goal_sample) > 0)
    steps = np.hypot(*np.diff(plan.xy_m, axis=0).T)
    assert steps.max() <= spacing + 1e-6  # constant speed: no teleport anywhere
    # the route is no more than ~1.3x the goal-to-goal distance on gentle terrain
    legs = np.hypot(*np.diff(np.array([sc.mission.start_xy_m, *goals]), axis=0).T)
    assert legs.sum() <= plan.distance_m <= 1.3 * legs.sum()


def test_route_avoids_impassable_cells(devon) -> None:  # type: ignore[no-untyped-def]
    sc, dem, _, plan = devon
    cost = slope_cost(dem, sc.mission.max_slope_rad)
    i, j = dem.cell_of(plan.xy_m[:, 0], plan.xy_m[:, 1])
    assert np.all(np.isfinite(cost[i, j]))


def test_schedule_and_energy_are_consistent(devon) -> None:  # type: ignore[no-untyped-def]
    sc, _, _, plan = devon
    dt_s = np.diff(plan.t_ns) / 1e9
    np.testing.assert_allclose(dt_s, SAMPLE_S)
    m = sc.mission
    assert m.start_window_open_ns <= plan.start_ns < m.start_window_open_ns + m.start_window_s * 1e9
    cap = sc.rover.battery.capacity_wh
    assert np.all((plan.energy_wh >= 0) & (plan.energy_wh <= cap))
    # energy changes only by what the power balance allows over one step (with efficiencies)
    de = np.diff(plan.energy_wh)
    max_step_wh = (plan.solar_w.max() + plan.load_w.max()) * SAMPLE_S / 3600
    assert np.all(np.abs(de) <= max_step_wh + 1e-9)


def test_goal_on_impassable_terrain_is_refused(devon) -> None:  # type: ignore[no-untyped-def]
    sc, dem, _, _ = devon
    cost = slope_cost(dem, sc.mission.max_slope_rad)
    wall = np.argwhere(~np.isfinite(cost))
    if wall.size == 0:
        cost = cost.copy()
        cost[100, 100] = np.inf
        wall = np.array([[100, 100]])
    xs, ys = dem.cell_centres_xy_m()
    bad = (xs[tuple(wall[0])], ys[tuple(wall[0])])
    with pytest.raises(InfeasiblePlan, match="impassable"):
        route_xy_m(dem, cost, np.array([sc.mission.start_xy_m, bad]))
    outside = (1e6, 0.0)
    with pytest.raises(InfeasiblePlan, match="outside the DEM"):
        route_xy_m(dem, cost, np.array([sc.mission.start_xy_m, outside]))
    assert dataclasses.is_dataclass(sc)


def test_required_energy_inverts_the_battery_step() -> None:
    """Backward required energy against a forward check: starting at R keeps every step
    above reserve and ends above the final minimum; starting a hair below R does not."""
    from sunsync.datasets.rover import BatteryParams, integrate_battery_wh
    from sunsync.planning.energy import required_energy_wh

    battery = BatteryParams(
        capacity_wh=350.0, charge_efficiency=0.9, discharge_efficiency=0.85, reserve_wh=70.0
    )
    rng = np.random.default_rng(12)
    for _ in range(50):
        power = rng.normal(-20.0, 150.0, 200)
        req = required_energy_wh(power, 60.0, battery, final_min_wh=300.0)
        if not np.isfinite(req[0]):
            continue
        e = integrate_battery_wh(req[0], power, 60.0, battery)
        assert e.min() >= battery.reserve_wh - 1e-9 and e[-1] >= 300.0 - 1e-9
        below = integrate_battery_wh(req[0] - 1e-3, power, 60.0, battery)
        if req[0] > battery.reserve_wh + 1e-3:  # R is the least: a little less fails somewhere
            assert below.min() < battery.reserve_wh or below[-1] < 300.0
