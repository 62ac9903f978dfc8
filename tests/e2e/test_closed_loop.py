"""The closed loop in the physics world (issue 7 "Navigation cycle", issue 8 "what one
navigation cycle uses"), and its small parts against slow references."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
from sunsync.datasets.records import CmdArc
from sunsync.datasets.scenarios import load_scenario, load_terrain
from sunsync.localization.live_pose import compose_planar, planar_delta
from sunsync.navigation.course_map import CourseGrid
from sunsync.perception.traversability import TraversabilityMap, TraversabilityParams
from sunsync.sim.rocks import Rocks, empty_rocks, form_vertices_m, rock_forms
from sunsync.sim.tiles import TileSpec

from sunsync.closed_loop import (
    ClosedLoopConfig,
    cspace_growth_m,
    half_width_m,
    run_closed_loop,
    steering_command,
)
from sunsync.closed_loop_result import heading_errors_rad
from sunsync.course_rocks import corridor_ground, course_rocks, covered_fraction, truth_way


def test_planar_delta_then_compose_recovers_the_odometry_pose() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi)])
        b = np.array([*rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi)])
        Ta = compose_planar(np.eye(4), *a)
        Tb = compose_planar(Ta, *planar_delta(a, b))
        # odom pose b by composing a's pose with the delta: exact up to rounding
        assert np.allclose(Tb[:2, 3], b[:2], atol=1e-9)
        assert math.isclose(
            math.atan2(Tb[1, 0], Tb[0, 0]), math.atan2(math.sin(b[2]), math.cos(b[2])), abs_tol=1e-9
        )


def test_heading_error_against_a_loop() -> None:
    rng = np.random.default_rng(2)
    poses = np.column_stack([rng.uniform(-10, 10, (50, 2)), rng.uniform(-7, 7, 50)])
    goal = (3.0, -4.0)
    got = heading_errors_rad(poses, goal)
    for p, e in zip(poses, got, strict=True):
        b = math.atan2(goal[1] - p[1], goal[0] - p[0])
        d = (p[2] - b) % (2 * math.pi)
        assert math.isclose(e, min(d, 2 * math.pi - d), abs_tol=1e-9)


def test_steering_command_inverts_cmd_arc() -> None:
    assert math.isinf(steering_command(CmdArc(0, "base_link", 0.3, 0.0)).arc_radius_m)
    cmd = steering_command(CmdArc(0, "base_link", 0.3, 0.3 / -5.0))
    assert math.isclose(cmd.arc_radius_m, -5.0) and cmd.speed_mps == 0.3


def test_course_grid_paste_and_growth_against_a_slow_reference() -> None:
    p = TraversabilityParams(size_m=6.0)
    trav = TraversabilityMap(p, (3.1, 2.2))
    rng = np.random.default_rng(3)
    trav.certainty = rng.uniform(0, 1, trav.shape) * (rng.random(trav.shape) < 0.7)
    trav.step_m = np.where(rng.random(trav.shape) < 0.03, 1.0, 0.0)  # a few impassable
    grid = CourseGrid.spanning(
        np.array([[0.0, 0.0], [10.0, 5.0]]), 1.0, p.cell_m, 1.0, 0.6, 0.5, 5.0
    )
    grid.paste(trav)
    cost, cert = trav.cost_and_certainty()
    # slow reference: cell by cell through map coordinates
    eff = np.full(grid.shape, 1.0)
    doubt = np.full(grid.shape, 1.0)
    for r in range(trav.shape[0]):
        for c in range(trav.shape[1]):
            x = trav.origin_xy_m[0] + (c + 0.5) * p.cell_m
            y = trav.origin_xy_m[1] + (r + 0.5) * p.cell_m
            gr, gc = grid.cell_of((x, y))
            if cert[r, c] > 0:
                k = cost[r, c]
                if math.isinf(k) and cert[r, c] < 0.5:
                    k = 5.0
                    doubt[gr, gc] = 1.0 + cert[r, c] * (k - 1.0)
                eff[gr, gc] = np.inf if math.isinf(k) else 1.0 + cert[r, c] * (k - 1.0)
    assert np.allclose(grid.effective_cost(), eff, equal_nan=False)
    grown = np.array(eff)
    for r in range(grid.shape[0]):
        for c in range(grid.shape[1]):
            for rr in range(max(r - 3, 0), min(r + 4, grid.shape[0])):
                for cc in range(max(c - 3, 0), min(c + 4, grid.shape[1])):
                    if math.hypot(rr - r, cc - c) * p.cell_m <= 0.6:
                        grown[r, c] = max(grown[r, c], doubt[rr, cc])
                        if math.isinf(eff[rr, cc]):
                            grown[r, c] = np.inf
    assert np.array_equal(
        np.isinf(grid.local_map((-50.0, -50.0), 0.5).effective_cost()), np.isinf(grown)
    )
    assert np.allclose(
        grid.local_map((-50.0, -50.0), 0.5).effective_cost()[~np.isinf(grown)],
        grown[~np.isinf(grown)],
    )


def test_course_rocks_cover_the_asked_fraction() -> None:
    sc = load_scenario("devon-2001")
    sx, sy = sc.mission.start_xy_m
    origin, size = (sx, sy - 10.0), (40.0, 20.0)
    ground = corridor_ground(load_terrain(sc).dem, TileSpec(), 5, origin, size)
    for d in (0.069, 0.2):
        rocks = course_rocks(ground, d, np.random.default_rng(4), np.zeros((0, 2)), 0.0)
        # reached, overshot by at most one boulder: 2 m across, 3.1 m^2 of the 800 m^2
        got = covered_fraction(rocks, origin, size, 0.1)
        assert d <= got < d + 3.2 / 800.0
        assert np.all(rocks.heights_m > 0.2)  # every course rock is impassable (section 2.1)


def _discs(xy_m: list[tuple[float, float]], radius_m: float) -> Rocks:
    """Cylinder-like stand-ins: only centres and bounding radii matter to the raster."""
    n = len(xy_m)
    centres = np.column_stack([np.asarray(xy_m, dtype=np.float64), np.zeros(n)])
    hull = np.zeros((4, 3))
    return Rocks(
        centres,
        np.full(n, 0.5),
        np.full(n, radius_m),
        (hull,) * n,
        np.zeros(n, dtype=np.intp),
        np.full(n, 2 * radius_m),
        np.zeros(n),
    )


def test_truth_path_goes_round_a_wall_through_its_gap_and_is_none_when_closed() -> None:
    # a wall of 0.5 m discs across a 20 m-wide, 40 m-long grid at x = 20 m, with a 5 m
    # gap between disc edges centred 6 m off the line; grown by 1.2 m (half-width + clearance)
    origin, size, grow = (0.0, -10.0), (40.0, 20.0), 1.2
    ys = [y for y in np.arange(-10.0, 10.01, 0.5) if not 3.0 < y < 9.0]
    wall = _discs([(20.0, float(y)) for y in ys], 0.5)
    way = truth_way(wall, (2.0, 0.0), (38.0, 0.0), origin, size, grow)
    assert way is not None
    got = way.length_m
    # the way through the gap: at least the straight legs via its centre (6 m off), at
    # most those plus the 8-connected grid's detour (<= 8.3 % over a straight line) and
    # a cell at each end
    via = 2 * math.hypot(18.0, 6.0)
    assert via - 0.4 <= got <= via * 1.083 + 0.4
    closed = _discs([(20.0, float(y)) for y in np.arange(-10.0, 10.01, 0.5)], 0.5)
    assert truth_way(closed, (2.0, 0.0), (38.0, 0.0), origin, size, grow) is None
    # a rock on the goal closes the way, unless the goal disc is kept free as the
    # navigator keeps it (it stops on entering that disc)
    on_goal = _discs([(38.3, 0.2)], 0.5)
    assert truth_way(on_goal, (2.0, 0.0), (38.0, 0.0), origin, size, grow) is None
    free = truth_way(on_goal, (2.0, 0.0), (38.0, 0.0), origin, size, grow, goal_radius_m=2.0)
    assert free is not None and free.length_m <= 36.0 * 1.083 + 0.4
    # a gap narrower than the grown rover (2.0 m between disc edges < 2 x 1.2 m) is closed
    narrow = [y for y in np.arange(-10.0, 10.01, 0.5) if not 4.6 < y < 7.4]
    assert (
        truth_way(
            _discs([(20.0, y) for y in narrow], 0.5), (2.0, 0.0), (38.0, 0.0), origin, size, grow
        )
        is None
    )


Point = Callable[[float], np.ndarray]


def _heading_error_by_quad(vertices: np.ndarray, goal: np.ndarray, stop_m: float) -> float:
    """The mean |heading - bearing to the goal| along a polyline, by adaptive quadrature
    over each segment's length: the slow obvious reference for `TruthWay`."""
    total, length = 0.0, 0.0
    for a, b in itertools.pairwise(vertices):
        seg = float(np.hypot(*(b - a)))
        heading = math.atan2(b[1] - a[1], b[0] - a[0])

        def point(s: float, a: np.ndarray = a, b: np.ndarray = b, seg: float = seg) -> np.ndarray:
            return a + (b - a) * s / seg

        def err(s: float, heading: float = heading, point: Point = point) -> float:
            to_goal = goal - point(s)
            d = heading - math.atan2(to_goal[1], to_goal[0])
            return abs(math.atan2(math.sin(d), math.cos(d)))

        # the part of the segment outside the stop radius (a disc: an interval)
        hi = seg
        if np.hypot(*(goal - b)) <= stop_m:
            hi = scipy.optimize.brentq(
                lambda s, point=point: float(np.hypot(*(goal - point(s)))) - stop_m, 0.0, seg
            )
        total += scipy.integrate.quad(err, 0.0, hi, limit=200)[0]
        length += hi
    return math.degrees(total / length)


def test_the_truth_ways_heading_error_straight_and_round_a_wall() -> None:
    origin, size, grow = (0.0, -10.0), (40.0, 20.0), 1.2
    free = truth_way(empty_rocks(), (2.0, 0.0), (38.0, 0.0), origin, size, grow)
    assert free is not None
    assert free.taut_xy_m.tolist() == [[2.0, 0.0], [38.0, 0.0]]  # pulled straight
    assert free.heading_error_deg((38.0, 0.0), 2.0) == pytest.approx(0.0, abs=1e-9)
    # the wall of the test above: the taut way bends at the grown gap's near corners
    ys = [y for y in np.arange(-10.0, 10.01, 0.5) if not 3.0 < y < 9.0]
    way = truth_way(_discs([(20.0, float(y)) for y in ys], 0.5), (2.0, 0.0), (38.0, 0.0),
                    origin, size, grow)  # fmt: skip
    assert way is not None
    taut = way.taut_xy_m
    assert 3 <= len(taut) <= 8  # a few straight legs, not the grid's staircase
    assert np.all(np.abs(taut[1:-1, 1] - 6.0) < 1.5)  # through the gap, 6 m off the line
    got = way.heading_error_deg((38.0, 0.0), 2.0)
    want = _heading_error_by_quad(taut, np.array([38.0, 0.0]), 2.0)
    assert got == pytest.approx(want, abs=0.05)  # 5 cm sampling against quadrature, deg
    assert 10.0 < got < 40.0  # a 6 m detour over 36 m turns the rover well off the bearing


def _boulder(x_m: float, y_m: float, z_m: float, diameter_m: float) -> Rocks:
    hull = form_vertices_m(rock_forms()[0], diameter_m) + np.array([x_m, y_m, z_m])
    radius = float(np.hypot(hull[:, 0] - x_m, hull[:, 1] - y_m).max())
    return Rocks(
        np.array([[x_m, y_m, z_m]]),
        np.array([0.5 * diameter_m]),
        np.array([radius]),
        (hull,),
        np.array([0]),
        np.array([diameter_m]),
        np.array([0.0]),
    )


def test_rover_drives_around_a_rock_on_the_straight_line_to_the_goal() -> None:
    sc = load_scenario("devon-2001")
    sx, sy = sc.mission.start_xy_m
    goal = (sx + 16.0, sy)
    rx, ry = sx + 8.0, sy
    ground = corridor_ground(load_terrain(sc).dem, TileSpec(), 11, (rx - 2, ry - 2), (4.0, 4.0))
    rz = float(ground.elevation_at(np.array([rx]), np.array([ry]))[0])
    rock = _boulder(rx, ry, rz, 1.0)
    result = run_closed_loop(sc, 11, (sx, sy), 0.0, goal, ClosedLoopConfig(), rock)
    assert result.reached, result.summary()
    assert result.ended_by == "goal"
    assert result.collisions == 0
    # the rover's centre passed the rock by at least its half-width (0.9 m) plus the
    # rock's radius less 0.2 m of slack for the body's corners
    gap = np.hypot(result.path_xy_m[:, 0] - rx, result.path_xy_m[:, 1] - ry).min()
    assert gap > 0.9 + float(rock.radii_m[0]) - 0.2
    assert result.pose_error_m.max() < 0.5  # fused pose, not truth: close but not equal
    assert result.pose_error_m.max() > 0.0
    assert result.cycles > 10 and np.all(result.cycle_compute_ms > 0)


@pytest.mark.parametrize("density", [1.0, -0.1])
def test_course_density_out_of_range_is_refused(density: float) -> None:
    from sunsync.datasets.errors import SunsyncError

    from sunsync.nav_course import CourseSpec

    with pytest.raises(SunsyncError, match="density-fraction"):
        CourseSpec(density)


def test_the_course_grids_walls_stand_the_half_width_and_clearance_off_a_rock() -> None:
    """Perception marks the cells whose patch holds a rock; the course grid grows that by
    the rest of the half-width and clearance, not all of it again. A 0.5 m box, 0.4 m
    tall, on flat ground, densely sampled; the walls along the row through it."""
    sc = load_scenario("devon-2001")
    cfg = ClosedLoopConfig()
    p = cfg.traversability
    trav = TraversabilityMap(TraversabilityParams(size_m=8.0), (4.0, 4.0))
    g = np.arange(0.0, 8.0, 0.02)
    x, y = np.meshgrid(g, g)
    lo, hi, h = 3.8, 4.3, 0.4
    z = np.where((x >= lo) & (x <= hi) & (y >= lo) & (y <= hi), h, 0.0)
    zs = np.arange(0.0, h, 0.02)
    faces = [
        np.column_stack([np.full_like(zs, xf), np.full_like(zs, yf), zs])
        for xf in np.arange(lo, hi, 0.02)
        for yf in (lo, hi)
    ]
    trav.update(np.vstack([np.column_stack([x.ravel(), y.ravel(), z.ravel()]), *faces]))
    grid = CourseGrid.spanning(
        np.array([[0.0, 0.0], [8.0, 8.0]]), 0.0, p.cell_m, p.min_cost, cspace_growth_m(sc, cfg)
    )
    grid.paste(trav)
    r = grid.cell_of((4.05, 4.05))[0]
    edges_m = grid.origin_xy_m[0] + np.arange(grid.shape[1] + 1) * p.cell_m
    wall = np.flatnonzero(np.isinf(grid.cspace[r]))
    keep_out_m = (lo - edges_m[wall.min()], edges_m[wall.max() + 1] - hi)
    want_m = half_width_m(sc) + cfg.clearance_m
    for k in keep_out_m:
        # never closer than the half-width and clearance; at most a cell more, as the
        # wall ends on a cell edge and the rock's edge lies anywhere in its cell (grown
        # by the whole half-width and clearance again, the walls stood 1.55-1.7 m off)
        assert want_m - 1e-6 <= k <= want_m + p.cell_m + 1e-6


def test_course_grid_clearance_cost_against_a_slow_reference() -> None:
    p = TraversabilityParams(size_m=6.0)
    trav = TraversabilityMap(p, (3.1, 2.2))
    rng = np.random.default_rng(5)
    trav.certainty = np.ones(trav.shape)
    trav.step_m = np.where(rng.random(trav.shape) < 0.02, 1.0, 0.0)  # a few impassable
    args = (np.array([[0.0, 0.0], [10.0, 5.0]]), 1.0, p.cell_m, 1.0, 0.6)
    plain = CourseGrid.spanning(*args)
    grid = CourseGrid.spanning(*args, clearance_m=1.0, clearance_cost=3.0)
    plain.paste(trav)
    grid.paste(trav)
    base = plain.local_map((-50.0, -50.0), 0.5).effective_cost()
    got = grid.local_map((-50.0, -50.0), 0.5).effective_cost()
    walls = np.argwhere(np.isinf(base))
    assert walls.size  # the draw has walls to keep off
    want = base.copy()
    for r, c in np.argwhere(np.isfinite(base)):  # slow reference, cell by cell
        d_m = np.hypot(*(walls - (r, c)).T).min() * p.cell_m
        want[r, c] += 3.0 * max(0.0, 1.0 - d_m / 1.0)
    assert np.array_equal(np.isinf(got), np.isinf(want))  # clearance never makes walls
    assert np.allclose(got[np.isfinite(got)], want[np.isfinite(want)], rtol=0, atol=1e-9)


def test_a_leg_that_does_not_close_on_its_goal_ends_as_stuck() -> None:
    """The progress watchdog is wired to the leg: asked for a 50 m gain in 5 s of driving,
    which 0.3 m/s cannot give, a clear 16 m leg ends unreached after ~5 s (its timeout is
    220 s)."""
    sc = load_scenario("devon-2001")
    sx, sy = sc.mission.start_xy_m
    cfg = ClosedLoopConfig(no_progress_m=50.0, no_progress_s=5.0)
    result = run_closed_loop(sc, 11, (sx, sy), 0.0, (sx + 16.0, sy), cfg)
    assert not result.reached
    assert result.ended_by == "no_progress" and result.summary()["ended_by"] == "no_progress"
    # 5 s of 1.5 Hz cycles after the mark, which waits for the first fused pose (measured:
    # 6.7 s in all); at most 4 cycles more, far from the timeout
    assert 5.0 <= result.mission_s <= 5.0 + 4 * (1 / 1.5)
