"""The numbers behind the mission report's figures (sunsync.mission_metrics) and
issue 8's figure table (sunsync.mission_targets), on small hand-made missions."""

import dataclasses
import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from sunsync.navigation.executive import LOOP_TOLERANCE_M, ExecutiveConfig, Route
from sunsync.planning.plan import Plan
from sunsync.sim.kinematic import TruthLog

from sunsync.mission_data import MissionData
from sunsync.mission_metrics import (
    LOCATE_WINDOW,
    _route_targets,
    executed_pointing_deg,
    goal_reached_ns,
    heading_errors_deg,
    localization_errors_m,
    planned_pointing_deg,
)
from sunsync.mission_targets import figure_rows
from sunsync.report_panels import power_figure

S = 1_000_000_000
T0 = 1_000_000 * S


def _plan(t_s: list[float], xy: list[tuple[float, float]], yaw_deg: list[float], v: list[float]):  # type: ignore[no-untyped-def]
    n = len(t_s)
    return Plan(
        "test",
        T0 + (np.array(t_s) * S).astype(np.int64),
        np.array(xy, dtype=float),
        np.radians(yaw_deg),
        np.array(v, dtype=float),
        np.full(n, 100.0),
        np.zeros(n),
        np.zeros(n),
        np.array([n - 1]),
        10.0,
    )


def _truth(
    t_s: np.ndarray, xy: np.ndarray, yaw_rad: np.ndarray, speed: np.ndarray, sun: np.ndarray
) -> TruthLog:
    n = len(t_s)
    return TruthLog(
        [T0 + (t_s * S).astype(np.int64)],
        [np.column_stack([xy, np.zeros(n)])],
        [yaw_rad],
        [speed],
        [np.full(n, 100.0)],
        [np.zeros(n)],
        [np.zeros(n)],
        [np.broadcast_to(sun, (n, 3)).copy()],
    )


def _data(plans: list[tuple[int, Plan]], truth: TruthLog, **kw: Any) -> MissionData:
    """A MissionData with only what the metric under test reads."""
    north = np.array([[0.0, 0.9, math.sqrt(1 - 0.81)]] * 2)
    lighting = SimpleNamespace(t_ns=np.array([T0 - 3600 * S, T0 + 86400 * S]), sun_enu=north)
    fields: dict[str, Any] = {
        "scenario": None,
        "dem": None,
        "lighting": lighting,
        "plans": tuple(plans),
        "truth": truth,
        "fused": None,
        "ate_m": 0.0,
        "mode_changes": (),
        "fault_episodes": (),
        "replan_log": (),
        "operator_t_ns": (),
        "timeline": None,
        "onboard_summary": {},
    }
    fields.update(kw)
    return MissionData(**fields)


def test_pointing_sign_follows_the_paper() -> None:
    """Section 3.5: positive is the Sun forward of the panel normal, negative aft. The
    normal is 90 deg left of travel; with the Sun due north, heading 10 deg north of
    east turns the normal 10 deg west of north, so the Sun lies 10 deg forward of it."""
    t = np.arange(4.0)
    sun = np.array([0.0, 0.95, math.sqrt(1 - 0.95**2)])
    yaw = np.radians([10.0, -10.0, 0.0, 0.0])
    truth = _truth(t, np.zeros((4, 2)), yaw, np.array([0.3, 0.3, 0.3, 0.0]), sun)
    got = executed_pointing_deg(truth)
    np.testing.assert_allclose(got.value, [10.0, -10.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(got.weight_s, [1.0, 1.0, 1.0])  # 1 Hz: a second each


def test_planned_pointing_is_weighted_by_time_over_each_plan_followed() -> None:
    # plan A: 60 s driving east (angle 0), 180 s driving at yaw -25 (angle -25), then waits
    a = _plan(
        [0, 60, 240, 300],
        [(0, 0), (18, 0), (70, -20), (70, -20)],
        [0, -25, -25, 0],
        [0.3, 0.3, 0, 0],
    )
    # replanned at 120 s: plan B drives 100 s at yaw +35 (angle +35), then waits
    b = _plan([120, 220, 400], [(30, -5), (60, 10), (60, 10)], [35, 35, 0], [0.3, 0, 0])
    truth = _truth(
        np.arange(400.0),
        np.zeros((400, 2)),
        np.zeros(400),
        np.zeros(400),
        np.array([0.0, 0.9, 0.436]),
    )
    got = planned_pointing_deg(_data([(T0, a), (T0 + 120 * S, b)], truth))
    order = np.argsort(got.value)
    # the Sun is due north throughout: the angle is the yaw (tolerance: float noise)
    np.testing.assert_allclose(got.value[order], [-25.0, 0.0, 35.0], atol=1e-6)
    np.testing.assert_allclose(got.weight_s[order], [60.0, 60.0, 100.0])  # A's -25 cut at 120 s
    pct = got.percent_per_bin()
    assert pct.sum() == pytest.approx(100.0)
    assert pct[np.searchsorted(np.arange(-180, 181, 10), 35, side="right") - 1] == pytest.approx(
        100 * 100 / 220
    )


def _slow_targets(nodes: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """The executive's own progress logic, one position at a time (Route.locate)."""
    route = Route(
        nodes, *(np.zeros(len(nodes)) for _ in range(4)), np.zeros(0), np.zeros(0), np.zeros(0)
    )  # type: ignore[arg-type]
    arrive = ExecutiveConfig().arrive_m
    node, out = 0, []
    for p in pos:
        m, _ = route.locate((float(p[0]), float(p[1])), node, LOCATE_WINDOW)
        if m + 1 < len(nodes) and math.dist(p, nodes[m + 1]) < arrive:
            m += 1
        node = max(node, m)
        out.append(min(node + 1, len(nodes) - 1))
    return np.array(out)


def test_route_targets_match_the_executive_logic_on_a_looping_route() -> None:
    rng = np.random.default_rng(5)
    # a route that doubles back over itself, and noisy positions driven along it
    angle = np.linspace(0, 3 * np.pi, 60)
    nodes = np.column_stack([40 * np.cos(angle), 25 * np.sin(angle)]) + rng.normal(0, 2, (60, 2))
    dense = np.concatenate([np.linspace(nodes[i], nodes[i + 1], 7)[:-1] for i in range(59)])
    pos = dense + rng.normal(0, 1.0, dense.shape)
    fast = _route_targets(nodes, pos, LOCATE_WINDOW, LOOP_TOLERANCE_M, ExecutiveConfig().arrive_m)
    np.testing.assert_array_equal(fast, _slow_targets(nodes, pos))
    assert fast[-1] == len(nodes) - 1 and np.all(np.diff(fast) >= 0)


def _east_drive(duration_s: float) -> tuple[Plan, np.ndarray, TruthLog]:
    """A straight east route with nodes every 20 m, driven at 0.3 m/s heading 5 deg to
    the left of it: the plan, the true positions (1 Hz) and the truth log."""
    xs = np.arange(0.0, 101.0, 20.0)
    plan = _plan(list(xs / 0.3), [(x, 0.0) for x in xs], [0.0] * 6, [0.3] * 5 + [0.0])
    t = np.arange(0.0, duration_s)
    xy = np.column_stack([0.3 * t, np.zeros_like(t)])
    truth = _truth(
        t, xy, np.full(t.size, np.radians(5.0)), np.full(t.size, 0.3), np.array([0, 1.0, 0])
    )
    return plan, xy, truth


def test_heading_error_is_heading_minus_bearing_to_the_next_node() -> None:
    plan, xy, truth = _east_drive(300.0)
    got = heading_errors_deg(_data([(T0, plan)], truth))
    np.testing.assert_allclose(got.value, 5.0, atol=1e-9)
    # samples within a metre of the last node are arrival, not steering: left out
    assert got.weight_s.sum() == pytest.approx(np.count_nonzero(100.0 - xy[:, 0] > 1.0))


def test_at_physics_fidelity_the_heading_error_is_to_the_leg_being_driven() -> None:
    # the rover drives east 5 deg left of it; the first leg's goal lies east, the
    # second (from t = 100 s) is the node after a passed one, due north of the rover's
    # track: there the error is 5 - 90 deg, whatever the route locator would make of it
    plan, xy, truth = _east_drive(200.0)
    legs = ((T0, (1000.0, 0.0)), (T0 + 100 * S, (float(xy[100, 0]), 500.0)))
    got = heading_errors_deg(_data([(T0, plan)], truth, leg_targets=legs))
    first = np.arange(got.value.size) < 100
    np.testing.assert_allclose(got.value[first], 5.0, atol=1e-9)
    # due north of the sample at t = 100 s, then slightly behind as the rover goes on
    assert got.value[100] == pytest.approx(5.0 - 90.0, abs=1e-9)
    assert np.all(got.value[101:] < -85.0) and got.value.size == len(xy)


def test_goals_are_reached_in_order_from_the_true_path() -> None:
    corners = [(0.0, 0.0), (30.0, 0.0), (30.0, 30.0), (60.0, 30.0)]
    plan = _plan([0, 100, 200, 300], corners, [0, 90, 0, 0], [0.3, 0.3, 0.3, 0])
    plan = Plan(**{**plan.__dict__, "goal_sample": np.array([1, 2, 3])})
    # the rover drives the first two legs only
    t = np.arange(0.0, 200.0)
    east = np.column_stack([0.3 * t, 0 * t])
    north = np.column_stack([30 + 0 * t, 0.3 * (t - 100)])
    xy = np.where(t[:, None] < 100, east, north)
    truth = _truth(t, xy, np.zeros(t.size), np.full(t.size, 0.3), np.array([0, 1.0, 0]))
    scenario = SimpleNamespace(mission=SimpleNamespace(goals_xy_m=tuple(corners[1:])))
    reached = goal_reached_ns(_data([(T0, plan)], truth, scenario=scenario))
    got_s = (reached[:2] - T0) / S
    # the plan's goal samples lie on the goals: reach is the executive's 3 m (1 s: 1 Hz log)
    assert got_s[0] == pytest.approx((30.0 - 3.0) / 0.3, abs=1.0)
    assert got_s[1] == pytest.approx(100 + (30.0 - 3.0) / 0.3, abs=1.0)
    assert reached[2] == -1  # never reached


def test_localization_error_against_truth_at_each_keyframe() -> None:
    t = np.arange(10.0)
    truth = _truth(
        t, np.column_stack([t, 2 * t]), np.zeros(10), np.zeros(10), np.array([0, 1.0, 0])
    )
    # keyframes between the 1 Hz truth samples, and one after the log ends (left out)
    ft = np.append(t[:-1:2] + 0.5, 9.5)
    fused = SimpleNamespace(
        t_ns=T0 + (ft * S).astype(np.int64),
        position_m=np.column_stack([ft + 0.03, 2 * ft + 0.04, np.zeros(ft.size)]),
    )
    lt, err = localization_errors_m(_data([], truth, fused=fused))
    np.testing.assert_array_equal(lt, fused.t_ns[:-1])
    # the truth moves linearly: interpolated exactly (tolerance: float noise)
    np.testing.assert_allclose(err, 0.05, atol=1e-9)


def _summary(**kw: Any) -> dict[str, Any]:
    s = {
        "fidelity": "kinematic",
        "distance_m": 7222.7,
        "reached_final_goal": True,
        "battery_start_wh": 350.0,
        "battery_end_wh": 347.0,
        "battery_min_wh": 143.5,
        "reserve_wh": 70.0,
        "autonomy_fraction": {"autonomous": 1.0},
        "collisions": None,
        "ate_rmse_m": 0.026,
        "duration_s": 42946.0,
        "bag_bytes": 64e6,
    }
    s.update(kw)
    return s


def test_figure_rows_judge_each_target() -> None:
    rows = {r.figure: r for r in figure_rows(_summary(), 50.0, 2**30)}
    assert all(r.passed in (True, None) for r in rows.values())
    assert rows["collisions"].passed is None  # not modelled: never a pass
    assert rows["x real time"].value == pytest.approx(42946.0 / 50.0, abs=0.1)
    bad = {
        r.figure: r.passed
        for r in figure_rows(
            _summary(battery_end_wh=346.0, ate_rmse_m=0.11, distance_m=5990.0, collisions=1),
            61.0,
            4 * 2**30,
        )
    }
    # 346 < 350 - 1 % = 346.5; 11 cm > 10 cm; 61 s > 60 s; 4 GiB > 3 GiB
    assert bad["battery at the end"] is False and bad["localization ATE (unaligned, map)"] is False
    assert bad["circuit length"] is False and bad["collisions"] is False
    assert bad["wall time"] is False and bad["peak memory (RSS)"] is False
    # a summary from before peak_rss_bytes: not measured, so neither pass nor fail
    unmeasured = {r.figure: r for r in figure_rows(_summary(), 50.0, None)}
    assert unmeasured["peak memory (RSS)"].value is None
    assert unmeasured["peak memory (RSS)"].passed is None


def test_physics_wall_target_is_30_minutes_per_mission_day() -> None:
    day = _summary(fidelity="physics", duration_s=86400.0, collisions=0)
    rows = {r.figure: r for r in figure_rows(day, 1799.0, 2**30)}
    assert rows["wall time"].passed is True and rows["collisions"].passed is True
    rows = {r.figure: r for r in figure_rows(day, 1801.0, 2**30)}
    assert rows["wall time"].passed is False  # 48x real time is 1800 s for 24 h


def test_the_power_figures_predicted_series_follows_each_plan_while_followed() -> None:

    hour = 3600.0
    t = [0.0, hour, 2 * hour, 3 * hour]
    xy = [(0.0, 0.0)] * 4
    a = dataclasses.replace(_plan(t, xy, [0.0] * 4, [0.0] * 4), solar_w=np.full(4, 100.0))
    b = dataclasses.replace(_plan(t, xy, [0.0] * 4, [0.0] * 4), solar_w=np.full(4, 300.0))
    b = dataclasses.replace(b, t_ns=b.t_ns + int(1.5 * hour) * S)  # replanned at 1.5 h
    n = int(4 * hour)
    truth = _truth(
        np.arange(float(n)), np.zeros((n, 2)), np.zeros(n), np.zeros(n), np.array([0, 0.9, 0.4])
    )
    fig = power_figure(_data([(T0, a), (T0 + int(1.5 * hour) * S, b)], truth))
    series = fig.axes[1]
    # lines: actual solar, actual load, then the predictions (solar first)
    x_h, solar_w = series.lines[2].get_data()
    # half-hour bins: plan A's 100 W before the replan, plan B's 300 W after it, until
    # the truth ends at 4 h
    np.testing.assert_allclose(solar_w[np.asarray(x_h) < 1.5], 100.0)
    np.testing.assert_allclose(solar_w[np.asarray(x_h) > 1.5], 300.0)
    assert max(x_h) >= 3.5  # B's sample at 3.5 h; A's last is at 3 h
