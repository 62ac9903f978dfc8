"""The navigation cycle in closed loop on a map built from a known ground truth (a
stand-in for perception's map: the true obstacles, fully certain), driving the
commanded arcs exactly: it reaches the goal around a wall without touching it."""

import math

import numpy as np
import pytest
from sunsync.datasets.records import CmdArc
from sunsync.navigation.arcs import ArcSet, Footprint, LocalMap, arc_costs, arc_poses
from sunsync.navigation.cycle import (
    CYCLE_HZ,
    LOOKAHEAD_M,
    REVERSE_RADII_M,
    SWITCH_COST,
    Pose2D,
    best_reverse,
    continuations,
    interpolated_cost_to_goal,
    navigation_cycle,
    rear_clear,
)
from sunsync.navigation.dstar import DStarLite

CELL_M = 0.4
FOOT = Footprint(length_m=3.0, width_m=1.8, center_x_m=0.3)


def _truth() -> LocalMap:
    """40 x 40 m: a wall across x = 20 m with a 6 m gap near the top, and gentle cost."""
    n = 100
    cost = np.ones((n, n))
    yy, xx = np.mgrid[0:n, 0:n] * CELL_M
    cost += 0.5 * (xx > 30)  # rougher ground late in the course
    wall = (np.abs(xx - 20.0) < 0.6) & (yy < 30.0)
    cost[wall] = np.inf
    return LocalMap(cost, np.ones((n, n)), (0.0, 0.0), CELL_M)


def test_closed_loop_reaches_the_goal_around_the_wall_without_touching_it() -> None:
    local = _truth()
    goal_xy = (35.0, 10.0)
    start = Pose2D(0, 5.0, 10.0, 0.0)
    goal_cell = (int(goal_xy[1] / CELL_M), int(goal_xy[0] / CELL_M))
    start_cell = (int(start.y_m / CELL_M), int(start.x_m / CELL_M))
    dstar = DStarLite(
        np.ones_like(local.cost), goal_cell, start_cell, cell_size_m=CELL_M, c_min=1.0
    )
    arcs = ArcSet.default()
    pose, cmd = start, None
    computes = []
    speed = 0.3  # Table 1's top speed
    for _ in range(2000):
        res = navigation_cycle(pose, local, dstar, arcs, FOOT, speed, cmd, latency_s=0.0)
        computes.append(res.compute_s)
        assert res.arc_index >= 0, "every arc blocked"
        cmd = res.command
        k = cmd.yaw_rate_radps / cmd.speed_mps
        step = ArcSet(np.array([k]), np.array([speed * res.duration_s]))
        x, y, yaw = arc_poses(pose.x_m, pose.y_m, pose.yaw_rad, step, 1)[0, -1]
        pose = Pose2D(pose.t_ns + round(res.duration_s * 1e9), float(x), float(y), float(yaw))
        r, c, _ = local.cells(np.array([x, y]))
        assert np.isfinite(local.cost[r, c])  # never on the wall
        if math.hypot(x - goal_xy[0], y - goal_xy[1]) < 1.0:
            break
    assert math.hypot(pose.x_m - goal_xy[0], pose.y_m - goal_xy[1]) < 1.0
    assert pose.y_m > 0  # stayed on the map
    # the cycle's own compute fits the 1.5 Hz budget with room (median, shared machine)
    assert float(np.median(computes)) < 1.0 / CYCLE_HZ


def test_blocked_on_every_side_commands_a_stop() -> None:
    cost = np.full((50, 50), np.inf)
    cost[23:27, 23:27] = 1.0  # a pocket the footprint cannot leave
    local = LocalMap(cost, np.ones_like(cost), (-10.0, -10.0), CELL_M)
    dstar = DStarLite(np.ones((50, 50)), (0, 0), (25, 25), cell_size_m=CELL_M, c_min=1.0)
    res = navigation_cycle(Pose2D(0, 0.0, 0.0, 0.0), local, dstar, ArcSet.default(), FOOT, 0.3)
    assert res.arc_index == -1
    assert res.command.speed_mps == 0.0


def _dstar_for(local: LocalMap, goal_xy: tuple[float, float], start: Pose2D) -> DStarLite:
    goal_cell = (int(goal_xy[1] / CELL_M), int(goal_xy[0] / CELL_M))
    start_cell = (int(start.y_m / CELL_M), int(start.x_m / CELL_M))
    return DStarLite(local.effective_cost(), goal_cell, start_cell, cell_size_m=CELL_M, c_min=1.0)


def _slow_way_on(local: LocalMap, pose: Pose2D, arcs: ArcSet, foot: Footprint) -> list[bool]:
    """Per arc, one sweep at a time: the arc free and some continuation from its end free."""
    fan = continuations(LOOKAHEAD_M)
    out = []
    for k, length in zip(arcs.curvature_1pm, arcs.length_m, strict=True):
        one = ArcSet(np.array([k]), np.array([length]))
        cost, end = arc_costs(local, pose.x_m, pose.y_m, pose.yaw_rad, one, foot)
        ok = bool(np.isfinite(cost[0]))
        if ok:
            ok = any(
                np.isfinite(
                    arc_costs(local, *end[0], ArcSet(np.array([k2]), np.array([l2])), foot)[0][0]
                )
                for k2, l2 in zip(fan.curvature_1pm, fan.length_m, strict=True)
            )
        out.append(ok)
    return out


def _wall_ahead() -> LocalMap:
    """A wall 4.5 m ahead of (5.5, 20) across the whole width but for a gap far to the left."""
    n = 100
    cost = np.ones((n, n))
    yy, xx = np.mgrid[0:n, 0:n] * CELL_M
    cost[(np.abs(xx - 10.0) < 0.4) & (yy < 32.0)] = np.inf
    return LocalMap(cost, np.ones((n, n)), (0.0, 0.0), CELL_M)


def test_an_arc_that_ends_facing_a_wall_loses_to_one_that_leaves_a_way_on() -> None:
    # the short straight arc ends 3 m from the wall, where no 2.5 m turn clears it
    local = _wall_ahead()
    start = Pose2D(0, 5.5, 20.0, 0.0)
    arcs = ArcSet.default(lengths_m=(1.5, 3.0))
    foot = Footprint(2.8, 0.0)
    way_on = _slow_way_on(local, start, arcs, foot)
    assert not all(way_on)  # the case is a real choice
    dstar = _dstar_for(local, (30.0, 20.0), start)
    res = navigation_cycle(start, local, dstar, arcs, foot, 0.3, latency_s=0.0)
    assert res.arc_index >= 0
    assert way_on[res.arc_index]  # the chosen arc leaves a way on
    # boxed in closer (no arc leaves a way on), any free arc still counts
    near = Pose2D(0, 10.0 - 0.4 - 1.4 - 0.8, 20.0, 0.0)  # the nose 0.8 m off the wall
    short = ArcSet.default(lengths_m=(0.5, 1.5))
    assert not any(_slow_way_on(local, near, short, foot))
    res = navigation_cycle(near, local, _dstar_for(local, (30.0, 20.0), near), short, foot, 0.3)
    assert res.arc_index >= 0 and np.isfinite(res.arc_cost[res.arc_index])


def test_score_through_the_best_continuation_matches_a_slow_reference() -> None:
    # arc + min over continuations (continuation cost + D* cost-to-goal from its end),
    # each sweep and each query one at a time
    local = _wall_ahead()
    start = Pose2D(0, 5.5, 20.0, 0.3)
    arcs = ArcSet.default(lengths_m=(1.5, 3.0))
    foot = Footprint(2.8, 0.0)
    dstar = _dstar_for(local, (30.0, 20.0), start)
    res = navigation_cycle(start, local, dstar, arcs, foot, 0.3, latency_s=0.0)
    fan = continuations(LOOKAHEAD_M)
    for i, (k, length) in enumerate(zip(arcs.curvature_1pm, arcs.length_m, strict=True)):
        one = ArcSet(np.array([k]), np.array([length]))
        cost, end = arc_costs(local, start.x_m, start.y_m, start.yaw_rad, one, foot)
        best = math.inf
        for k2, l2 in zip(fan.curvature_1pm, fan.length_m, strict=True):
            c2, end2 = arc_costs(local, *end[0], ArcSet(np.array([k2]), np.array([l2])), foot)
            _, _, inside = local.cells(end2[0, :2])
            if np.isfinite(c2[0]) and inside:
                to_goal = _slow_interpolated(local, dstar, end2[0, :2])
                best = min(best, c2[0] + to_goal + _slow_metrication(dstar, end2[0, :2]))
        want = cost[0] + best
        if math.isinf(want):
            assert math.isinf(res.via_way_on[i])
        else:  # same sums in another order
            assert res.via_way_on[i] == pytest.approx(want, rel=1e-12)
    assert res.arc_index == int(np.argmin(res.via_way_on))


def _slow_interpolated(local: LocalMap, dstar: DStarLite, xy: np.ndarray) -> float:
    """Bilinear between the four nearest cell centres, one query each; unreachable
    neighbours dropped and the other weights renormalised."""
    rows, cols = local.cost.shape
    u = (xy[0] - local.origin_xy_m[0]) / local.cell_m - 0.5
    v = (xy[1] - local.origin_xy_m[1]) / local.cell_m - 0.5
    c0, r0 = math.floor(u), math.floor(v)
    num = den = 0.0
    for dr in (0, 1):
        for dc in (0, 1):
            w = (u - c0 if dc else 1 - (u - c0)) * (v - r0 if dr else 1 - (v - r0))
            r = min(max(r0 + dr, 0), rows - 1)
            c = min(max(c0 + dc, 0), cols - 1)
            g = dstar.cost_to_goal((r, c))
            if math.isfinite(g):
                num, den = num + w * g, den + w
    return num / den if den > 0 else math.inf


def _slow_metrication(dstar: DStarLite, xy: np.ndarray) -> float:
    """c_min x (Euclidean - octile) metres from the point to the goal cell's centre."""
    gx, gy = (dstar.goal[1] + 0.5) * CELL_M, (dstar.goal[0] + 0.5) * CELL_M
    dx, dy = abs(xy[0] - gx), abs(xy[1] - gy)
    return dstar.c_min * (math.hypot(dx, dy) - (max(dx, dy) + (math.sqrt(2) - 1) * min(dx, dy)))


def test_interpolated_cost_to_goal_matches_cells_at_centres_and_a_slow_reference() -> None:
    local = _wall_ahead()
    start = Pose2D(0, 5.5, 20.0, 0.3)
    dstar = _dstar_for(local, (30.0, 20.0), start)
    rng = np.random.default_rng(7)
    xy = rng.uniform(0.0, local.cost.shape[0] * CELL_M, size=(300, 2))
    got = interpolated_cost_to_goal(local, dstar, xy)
    want = np.array([_slow_interpolated(local, dstar, p) for p in xy])
    assert np.array_equal(np.isinf(got), np.isinf(want))
    np.testing.assert_allclose(got[np.isfinite(got)], want[np.isfinite(want)], rtol=1e-12)
    assert np.isinf(got).any() and np.isfinite(got).any()  # the wall is in the sample
    # at a cell centre the value is the cell's own
    r, c = np.array([10, 40, 70]), np.array([12, 5, 60])
    centres = np.column_stack([(c + 0.5) * CELL_M, (r + 0.5) * CELL_M])
    np.testing.assert_allclose(
        interpolated_cost_to_goal(local, dstar, centres), dstar.costs_to_goal(r, c), rtol=1e-12
    )


def test_switching_curvature_costs_and_holds_a_symmetric_choice() -> None:
    # an obstacle dead ahead on the centre line: both ways round cost the same, so the
    # command being executed decides, and a change of side pays the switch cost
    n = 100
    cost = np.ones((n, n))
    yy, xx = np.mgrid[0:n, 0:n] * CELL_M
    cost[np.hypot(xx - 16.0, yy - 20.0) < 1.5] = np.inf
    local = LocalMap(cost, np.ones((n, n)), (0.0, 0.0), CELL_M)
    start = Pose2D(0, 5.0, 20.0 + CELL_M / 2, 0.0)
    arcs = ArcSet.default()
    for k in (0.2, -0.2):
        current = CmdArc(0, "base_link", 0.3, 0.3 * k)
        dstar = _dstar_for(local, (30.0, 20.0 + CELL_M / 2), start)
        res = navigation_cycle(start, local, dstar, arcs, FOOT, 0.3, current, latency_s=0.0)
        assert np.sign(arcs.curvature_1pm[res.arc_index]) == np.sign(k)
        free = navigation_cycle(start, local, dstar, arcs, FOOT, 0.3, current, 0.0, switch_cost=0)
        # only a change of side is charged; on the same side or to straight it is free
        opposite = arcs.curvature_1pm * k < 0
        change = np.where(opposite, np.abs(arcs.curvature_1pm - k), 0.0)
        assert np.allclose(res.totals - free.totals, SWITCH_COST * change, rtol=0, atol=1e-9)
        assert opposite.any() and (~opposite).any()


MAX_CYCLES = 400


def _backed(pose: Pose2D, curvature_1pm: float, length_m: float) -> Pose2D:
    """Backing along `curvature_1pm` for `length_m`, integrated in 1 mm steps (the
    reference for `best_reverse`'s stop poses)."""
    x, y, yaw = pose.x_m, pose.y_m, pose.yaw_rad
    n = round(length_m / 1e-3)
    for _ in range(n):
        x -= 1e-3 * math.cos(yaw)
        y -= 1e-3 * math.sin(yaw)
        yaw -= 1e-3 * curvature_1pm
    return Pose2D(pose.t_ns, x, y, yaw)


def test_best_reverse_matches_a_slow_reference() -> None:
    # a wall 1 m ahead of the nose, the goal behind and to the left: each candidate
    # reverse swept on its own, its stop integrated, and the cycle run from there
    n = 100
    cost = np.ones((n, n))
    yy, xx = np.mgrid[0:n, 0:n] * CELL_M
    cost[np.abs(xx - 22.0) < 0.4] = np.inf
    cost[(np.abs(yy - 24.0) < 0.4) & (xx > 14.0)] = np.inf
    local = LocalMap(cost, np.ones((n, n)), (0.0, 0.0), CELL_M)
    foot = Footprint(2.8, 0.0)
    pose = Pose2D(0, 20.0 - 1.4 - 1.0, 20.0, 0.1)
    arcs = ArcSet.default(lengths_m=(1.5, 3.0))
    dstar = _dstar_for(local, (4.0, 30.0), pose)
    got = best_reverse(local, dstar, pose, arcs, foot, max_m=3.0)
    assert got is not None
    best, want = math.inf, None
    for k in (0.0, 1 / 2.5, 1 / 5.0, -1 / 2.5, -1 / 5.0):
        for length in np.arange(0.5, 3.01, 0.5):
            flipped = ArcSet(np.array([-k]), np.array([length]))
            c, _ = arc_costs(local, pose.x_m, pose.y_m, pose.yaw_rad + math.pi, flipped, foot)
            if not np.isfinite(c[0]):
                continue
            stop = _backed(pose, k, float(length))
            res = navigation_cycle(stop, local, dstar, arcs, foot, 0.3, latency_s=0.0)
            if c[0] + res.via_way_on.min() < best:
                best, want = c[0] + res.via_way_on.min(), (k, float(length))
    assert want is not None and want[0] != 0.0  # turning while backing pays here
    assert (got.curvature_1pm, got.length_m) == pytest.approx(want, abs=1e-9)
    # walled in behind as well: no reverse is free
    boxed = cost.copy()
    boxed[np.abs(xx - (pose.x_m - 1.4 - 0.6)) < 0.4] = np.inf
    walled = LocalMap(boxed, np.ones((n, n)), (0.0, 0.0), CELL_M)
    assert (
        best_reverse(walled, _dstar_for(walled, (4.0, 30.0), pose), pose, arcs, foot, 3.0) is None
    )


def _drive_out_of_pocket(radii_m: tuple[float, ...]) -> tuple[Pose2D, float]:
    """A pocket 5.6 m wide (walls' inner faces), closed 1 m ahead of the nose, the goal
    behind: the cycle drives its arcs exactly, and backs up by `best_reverse` with
    reverse arcs of `radii_m` when every arc is blocked (at half speed, as
    `sunsync.closed_loop`). Returns the pose 12 m from the goal (or the last, after
    MAX_CYCLES cycles) and the driving time to it."""
    n = 120
    cost = np.ones((n, n))
    yy, xx = np.mgrid[0:n, 0:n] * CELL_M
    pocket = (xx > 20.0) & (xx < 36.0) & (np.abs(yy - 24.0) < 3.6)
    inner = (xx > 20.0) & (xx < 35.2) & (np.abs(yy - 24.0) < 2.8)
    cost[pocket & ~inner] = np.inf
    local = LocalMap(cost, np.ones((n, n)), (0.0, 0.0), CELL_M)
    foot = Footprint(2.8, 0.0)
    arcs = ArcSet.default(lengths_m=(1.5, 3.0, 6.0))
    pose = Pose2D(0, 35.2 - 1.4 - 1.0, 24.0, 0.0)
    goal = (4.0, 24.0)
    dstar = _dstar_for(local, goal, pose)
    cmd, time_s = None, 0.0
    for _ in range(MAX_CYCLES):
        if math.hypot(pose.x_m - goal[0], pose.y_m - goal[1]) < 12.0:
            break
        res = navigation_cycle(pose, local, dstar, arcs, foot, 0.3, current=cmd, latency_s=0.0)
        if res.arc_index >= 0:
            cmd = res.command
            one = ArcSet(np.array([arcs.curvature_1pm[res.arc_index]]), np.array([0.2]))
            x, y, yaw = (
                float(v) for v in arc_poses(pose.x_m, pose.y_m, pose.yaw_rad, one, 1)[0, -1]
            )
            pose, time_s = Pose2D(0, x, y, yaw), time_s + 1.0 / CYCLE_HZ
            continue
        rev = best_reverse(local, dstar, pose, arcs, foot, max_m=4.0, radii_m=radii_m)
        if rev is None:
            break
        pose, cmd = _backed(pose, rev.curvature_1pm, rev.length_m), None
        time_s += rev.length_m / 0.15
    return pose, time_s


def test_reverse_arcs_turn_the_rover_out_of_a_pocket_narrower_than_its_turn() -> None:
    # 5.6 m between the walls: no 2.5 m-radius U-turn with the 2.8 m body fits, so it
    # turns by reversing and driving on. Arcs while backing turn it as well: out in
    # 102 s, where straight reverses (each forward arc turning it a little, each
    # reverse only undoing the advance) took 190 s
    out, with_arcs_s = _drive_out_of_pocket(REVERSE_RADII_M)
    assert out.x_m < 20.0 and abs(math.remainder(out.yaw_rad - math.pi, math.tau)) < 0.5
    _, straight_s = _drive_out_of_pocket(())
    assert with_arcs_s < 120.0 and straight_s > 1.5 * with_arcs_s


def test_rear_clear_reads_only_the_cells_a_straight_reverse_enters() -> None:
    n = 60
    cost = np.ones((n, n))
    xx = np.mgrid[0:n, 0:n][1] * CELL_M
    foot = Footprint(2.8, 0.0)
    pose = Pose2D(0, 12.0, 12.0, 0.0)  # body from x = 10.6 to 13.4 m
    cost[(xx > 13.1) & (xx < 13.5)] = np.inf  # cells 13.2-13.6 m, over the nose
    cost[(xx > 9.5) & (xx < 9.9)] = np.inf  # cells 9.6-10.0 m: 0.6-1.0 m behind the rear
    local = LocalMap(cost, np.ones((n, n)), (0.0, 0.0), CELL_M)
    assert rear_clear(local, pose, foot, 0.5)  # the nose's wall is not read
    assert not rear_clear(local, pose, foot, 0.7)
    # the full footprint swept backwards is blocked by the nose's wall at once
    c, _ = arc_costs(
        local, pose.x_m, pose.y_m, math.pi, ArcSet(np.zeros(1), np.ones(1) * 0.4), foot
    )
    assert math.isinf(c[0])


@pytest.mark.parametrize("bearing_deg", [10.0, 30.0])
def test_on_open_ground_facing_the_goal_off_the_grid_axes_the_rover_drives_straight(
    bearing_deg: float,
) -> None:
    # the octile cost-to-goal alone favours arcs toward the goal's row, column or
    # diagonal (it chose curvature 0.05 at 10 deg and -0.025 at 30 deg); with the
    # Euclidean correction open ground has no preferred direction but the goal's
    n = 100
    local = LocalMap(np.ones((n, n)), np.ones((n, n)), (0.0, 0.0), CELL_M)
    goal = (35.0, 10.0 + 30.0 * math.tan(math.radians(bearing_deg)))
    start = Pose2D(0, 5.0, 10.0, math.radians(bearing_deg))
    arcs = ArcSet.default()
    res = navigation_cycle(
        start, local, _dstar_for(local, goal, start), arcs, FOOT, 0.3, latency_s=0.0
    )
    assert arcs.curvature_1pm[res.arc_index] == 0.0
