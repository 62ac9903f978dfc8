"""The mission executive on hand-made plans: slack and margin against the schedule,
waiting at early arrivals, replanning when late and free to drive (not when held),
and an unreachable goal as a fault, not a crash."""

import numpy as np
import pytest
from sunsync.datasets.errors import InfeasiblePlan
from sunsync.navigation.executive import ExecutiveConfig, MissionExecutive, PoseTracker, Route
from sunsync.planning.plan import Plan

NS = 1_000_000_000


def _plan(t0: int = 0) -> Plan:
    """100 m east at 0.25 m/s (400 s), a 600 s charge at (100, 0), then 100 m north."""
    t = t0 + np.array([0, 400, 700, 1000, 1400]) * NS
    xy = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    speed = np.array([0.25, 0.0, 0.0, 0.25, 0.0])
    energy = np.array([300.0, 290.0, 310.0, 330.0, 320.0])
    return Plan("test", t, xy, np.zeros(5), speed, energy, energy * 0, energy * 0,
                np.array([1, 4]), 100.0)  # fmt: skip


def _dip(t0: int = 0) -> Plan:
    """_plan's route, its energy dipping to 110 Wh at its first node (reserve 100)."""
    t = t0 + np.array([0, 400, 700, 1000, 1400]) * NS
    xy = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    energy = np.array([300.0, 110.0, 310.0, 330.0, 320.0])
    return Plan("dip", t, xy, np.zeros(5), np.array([0.25, 0.0, 0.0, 0.25, 0.0]), energy,
                energy * 0, energy * 0, np.array([1, 4]), 100.0)  # fmt: skip


def test_route_merges_waits_and_gives_deadlines() -> None:
    r = Route.of(_plan())
    assert r.xy_m.tolist() == [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]
    assert (r.leave_ns // NS).tolist() == [0, 1000, 1400]
    assert r.deadline_ns(0, 0.5) == 200 * NS  # halfway along the first leg
    assert r.energy_at(1, 0.0, 550 * NS) == pytest.approx(300.0)  # mid-charge, by time


def test_slack_on_time_early_and_late() -> None:
    ex = MissionExecutive(_plan(), None)
    on_time = ex.update(200 * NS, (50.0, 0.3), 295.0, True).status
    assert on_time.schedule_slack_s == pytest.approx(0.0, abs=1.0)  # 0.3 m off the line
    assert on_time.energy_margin_wh == pytest.approx(0.0, abs=0.1)
    early = ex.update(420 * NS, (99.0, 0.0), 290.0, True).status
    assert early.schedule_slack_s == pytest.approx(580.0)  # arrived: waits until 1000 s
    assert early.goal_index == 1
    _, hold = ex.target(420 * NS)
    assert hold == 1000 * NS  # an early arrival waits for the plan's departure
    late = ex.update(1300 * NS, (100.0, 20.0), 300.0, True).status
    assert late.schedule_slack_s == pytest.approx(1080.0 - 1300.0)  # 20 m = 80 s in


def test_replans_when_late_and_free_not_while_held() -> None:
    calls = []

    def replanner(xy, t_ns, wh, goal):  # type: ignore[no-untyped-def]
        calls.append((xy, t_ns, wh, goal))
        return _plan(t_ns)

    cfg = ExecutiveConfig(lateness_s=300.0, held_after_s=60.0)
    ex = MissionExecutive(_plan(), replanner, cfg)
    ex.update(100 * NS, (25.0, 0.0), 300.0, True)
    for t in (200, 400, 600, 800):  # held at 25 m: later and later, not moving
        ex.update(t * NS, (25.0, 0.0), 300.0, True)
    assert calls == []
    upd = ex.update(830 * NS, (30.0, 0.0), 300.0, True)  # moving again, 600 s late
    assert upd.new_plan is not None and ex.replans == 1
    assert calls[0][3] == 0  # the next goal is still the first
    assert ex.update(840 * NS, (30.5, 0.0), 300.0, False).new_plan is None  # on its new plan


def test_unreachable_goal_is_a_fault_not_a_crash() -> None:
    def replanner(xy, t_ns, wh, goal):  # type: ignore[no-untyped-def]
        raise InfeasiblePlan("goal 1 cannot be reached")

    ex = MissionExecutive(_plan(), replanner, ExecutiveConfig(lateness_s=60.0))
    ex.update(10 * NS, (1.0, 0.0), 300.0, True)
    upd = ex.update(500 * NS, (40.0, 0.0), 300.0, True)
    assert upd.fault is not None and upd.fault.active
    assert upd.fault.rule.fault == "goal_unreachable"
    assert ex.update(600 * NS, (45.0, 0.0), 300.0, True).fault is None  # not yet retried
    retry = ex.update(2400 * NS, (50.0, 0.0), 300.0, True)  # 30 min on: it tries again
    assert sum("infeasible" in str(r["result"]) for r in ex.replan_log) == 2
    assert retry.fault is None  # still unreachable: the fault stays raised, not re-raised
    assert "infeasible" in str(ex.replan_log[-1]["result"])


def test_pose_tracker_dead_reckons_through_a_dropout() -> None:
    pt = PoseTracker(min_baseline_m=5.0)
    yaw = 0.7  # odom starts at zero heading; map heading of travel is 0.7 rad
    for s in (0.0, 10.0):
        pt.on_fix(np.array([5 + s * np.cos(yaw), 2 + s * np.sin(yaw)]), np.array([s, 0.0]))
    pt.on_odometry(np.array([16.0, 0.0]))  # 6 m more on odometry, no fix
    x, y = pt.position()  # type: ignore[misc]
    assert x == pytest.approx(5 + 16 * np.cos(yaw), abs=1e-9)
    assert y == pytest.approx(2 + 16 * np.sin(yaw), abs=1e-9)


def test_replans_before_the_deficit_would_breach_the_reserve_ahead() -> None:
    """The plan dips to 110 Wh at 400 s (reserve 100): 40 Wh short at 100 s the rover
    would reach the dip at 70 Wh, past the 25 Wh guard under the reserve, long before
    the fixed 105 Wh deficit trips. 30 Wh short (80 Wh at the dip) it would not."""
    calls = []

    def replanner(xy, t_ns, wh, goal):  # type: ignore[no-untyped-def]
        calls.append(wh)
        return _plan(t_ns)

    ex = MissionExecutive(_dip(), replanner)
    # on the line at 100 s the plan holds 252.5 Wh
    assert ex.update(100 * NS, (25.0, 0.0), 222.5, True).new_plan is None  # 30 Wh short
    assert calls == []
    upd = ex.update(101 * NS, (25.25, 0.0), 212.0, True)  # 40 Wh short
    assert upd.new_plan is not None and len(calls) == 1


def test_the_guard_counts_from_the_plans_floor_not_the_bare_reserve() -> None:
    """A plan with a 50 Wh margin dips to 160 Wh (floor 150 Wh, reserve 100): 40 Wh short
    it would reach the dip at 120 Wh, 30 Wh under its floor and past the 25 Wh guard,
    though still 20 Wh above the reserve. 20 Wh short (140 Wh at the dip) it would not."""
    calls = []

    def replanner(xy, t_ns, wh, goal):  # type: ignore[no-untyped-def]
        calls.append(wh)
        return _plan(t_ns)

    dip = _dip()
    energy = np.array([300.0, 160.0, 310.0, 330.0, 320.0])
    ex = MissionExecutive(Plan(**{**dip.__dict__, "energy_wh": energy, "margin_wh": 50.0}),
                          replanner)  # fmt: skip
    # on the line at 100 s the plan holds 265 Wh
    assert ex.update(100 * NS, (25.0, 0.0), 245.0, True).new_plan is None  # 20 Wh short
    assert ex.update(101 * NS, (25.25, 0.0), 224.6, True).new_plan is not None  # 40 short
    assert len(calls) == 1


def test_a_new_plan_already_short_is_replanned_after_minutes_not_half_an_hour() -> None:
    """A replan whose plan is 40 Wh short again (the guard's trigger) is replanned once
    short_replan_interval_s (300 s) has passed, not min_replan_interval_s (1800 s)."""
    starts = []

    def replanner(xy, t_ns, wh, goal):  # type: ignore[no-untyped-def]
        starts.append(t_ns // NS)
        return _dip(t_ns)

    ex = MissionExecutive(_dip(), replanner)
    assert ex.update(101 * NS, (25.25, 0.0), 212.0, True).new_plan is not None
    # 100 s into the new plan, on its line at 25 m (252.5 Wh planned), 40 Wh short
    assert ex.update(201 * NS, (25.0, 0.0), 212.5, True).new_plan is None
    # 301 s into it at 75 m (157.5 Wh planned), still 40 Wh short: the dip ahead at
    # 110 Wh would be reached at 70 Wh, past the 25 Wh guard
    assert ex.update(402 * NS, (75.0, 0.0), 117.5, True).new_plan is not None
    assert starts == [101, 402]


def test_lateness_alone_still_waits_the_full_interval() -> None:
    """Late but not short of energy: the second replan waits min_replan_interval_s."""
    starts = []

    def replanner(xy, t_ns, wh, goal):  # type: ignore[no-untyped-def]
        starts.append(t_ns // NS)
        return _plan(t_ns - 600 * NS)  # a plan that is 600 s behind from the start

    ex = MissionExecutive(_plan(), replanner, ExecutiveConfig(lateness_s=300.0))
    ex.update(100 * NS, (1.0, 0.0), 300.0, True)
    assert ex.update(700 * NS, (2.0, 0.0), 300.0, True).new_plan is not None  # 690 s late
    assert ex.update(1100 * NS, (30.0, 0.0), 300.0, True).new_plan is None
    assert ex.update(2600 * NS, (60.0, 0.0), 300.0, True).new_plan is not None
    assert starts == [700, 2600]


def test_a_charge_manoeuvre_along_the_next_segment_is_still_the_charge() -> None:
    """At 500 s, 5 m up the segment after the node where the plan charges until 1000 s
    (a turn to face the Sun): still at the node, so the margin is against the charge's
    296.7 Wh at 500 s, not the 329.5 Wh the plan holds 5 m along after it."""
    ex = MissionExecutive(_plan(), None)
    ex.update(420 * NS, (99.0, 0.0), 291.0, True)
    st = ex.update(500 * NS, (100.0, 5.0), 297.0, True).status
    assert st.energy_margin_wh == pytest.approx(297.0 - (290.0 + 20.0 * 100 / 300), abs=0.01)
    assert st.schedule_slack_s == pytest.approx(500.0)
    moving = ex.update(1100 * NS, (100.0, 20.0), 330.0, True).status  # the plan has left
    assert moving.schedule_slack_s == pytest.approx(1080.0 - 1100.0)


def test_a_node_counted_reached_short_of_it_keeps_progress_on_its_approach() -> None:
    """The rover counts node 1 reached 2.5 m short of it (`arrive_m`); its next fix is
    still on the approach, which a later leg of the route retraces. Progress must stay
    on the approach, not jump to the later leg (session 15's 24 h run: 5 min after a
    replan it was placed 5.4 h ahead, 208 Wh short of the charged battery planned
    there, and replanned again, dropping two goals)."""
    t = np.array([0, 100, 200, 240, 400, 440, 560]) * NS
    xy = np.array(
        [[0.0, 0.0], [25.0, 0.0], [50.0, 0.0], [50.0, 10.0], [10.0, 10.0], [10.0, 0.0], [40.0, 0.0]]
    )
    energy = np.array([300.0, 290.0, 280.0, 270.0, 500.0, 500.0, 500.0])
    zeros = np.zeros(7)
    plan = Plan(
        "loop", t, xy, zeros, np.full(7, 0.25), energy, zeros, zeros, np.array([2, 6]), 100.0
    )
    ex = MissionExecutive(plan, None)
    ex.update(90 * NS, (22.5, 0.0), 291.0, True)  # within arrive_m of node 1
    status = ex.update(91 * NS, (22.75, 0.0), 291.0, True).status
    # on the approach: the plan's own energy there (~291 Wh) and its time (~91 s)
    assert abs(status.energy_margin_wh) < 5.0
    assert abs(status.schedule_slack_s) < 20.0
