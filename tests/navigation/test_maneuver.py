"""The multi-point turn out of a pocket narrower than the turning circle."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from sunsync.navigation.arcs import ArcSet, Footprint, LocalMap, arc_costs_from
from sunsync.navigation.dstar import DStarLite
from sunsync.navigation.maneuver import ManeuverParams, Segment, plan_maneuver

FloatGrid = NDArray[np.float64]

CELL_M = 0.25
BODY = Footprint(2.66, 0.0)  # Hyperion's centre line (`closed_loop.body_line`)
ARCS = ArcSet.default(lengths_m=(1.5, 3.0, 6.0))  # the closed loop's (`ClosedLoopConfig`)


def _room_and_dead_end() -> FloatGrid:
    """An open room 12 m x 20 m and, off its east wall, a dead-end corridor 2.5 m wide
    (of free centre-line space) and 4 m long: no 2.5 m arc turns round in it."""
    cost = np.full((80, 120), np.inf)  # 20 m x 30 m
    cost[:, :48] = 1.0  # the room, x < 12 m
    cost[36:46, 48:64] = 1.0  # the corridor, y 9..11.5 m, x 12..16 m
    return cost


def _dstar(
    cost: FloatGrid, goal_xy_m: tuple[float, float], start_xy_m: tuple[float, float]
) -> DStarLite:
    cell = lambda xy: (math.floor(xy[1] / CELL_M), math.floor(xy[0] / CELL_M))  # noqa: E731
    return DStarLite(cost, cell(goal_xy_m), cell(start_xy_m), cell_size_m=CELL_M, c_min=1.0)


def _drive(pose: tuple[float, float, float], plan: list[Segment]) -> list[FloatGrid]:
    """Each segment's start pose, as the controller would drive it (exact arcs)."""
    starts = []
    x, y, yaw = pose
    for seg in plan:
        starts.append(np.array([x, y, yaw]))
        s = -seg.length_m if seg.reverse else seg.length_m
        k = seg.curvature_1pm
        if abs(k) < 1e-12:
            x, y = x + s * math.cos(yaw), y + s * math.sin(yaw)
        else:
            x += (math.sin(yaw + k * s) - math.sin(yaw)) / k
            y += (math.cos(yaw) - math.cos(yaw + k * s)) / k
            yaw += k * s
    starts.append(np.array([x, y, yaw]))
    return starts


def _swept_free(local: LocalMap, starts: list[FloatGrid], plan: list[Segment]) -> bool:
    """Every segment swept over the centre line stays on finite cells (reverse: swept
    forward from the flipped heading along the opposite curvature)."""
    for p0, seg in zip(starts, plan, strict=False):
        flip = math.pi if seg.reverse else 0.0
        k = -seg.curvature_1pm if seg.reverse else seg.curvature_1pm
        arc = ArcSet(np.array([k]), np.array([seg.length_m]))
        c, _ = arc_costs_from(local, (p0 + np.array([0.0, 0.0, flip]))[None, :], arc, BODY)
        if not np.isfinite(c[0, 0]):
            return False
    return True


def test_a_rover_facing_a_dead_end_backs_and_turns_toward_d_stars_way() -> None:
    cost = _room_and_dead_end()
    local = LocalMap(cost, np.ones(cost.shape), (0.0, 0.0), CELL_M, 1.0)
    pose = (14.5, 10.25, 0.0)  # 1.5 m from the dead end, facing it
    goal = (3.0, 10.0)  # in the room, behind the rover
    dstar = _dstar(cost, goal, pose[:2])
    turn = plan_maneuver(local, np.ones(cost.shape, dtype=np.bool_), dstar, pose, ARCS, BODY)
    assert turn is not None
    plan = turn.segments
    assert any(seg.reverse for seg in plan)  # it cannot turn forward in 2.4 m
    starts = _drive(pose, plan)
    assert _swept_free(local, starts, plan)
    x, y, yaw = starts[-1]
    # out of the corridor, nearer the goal by D*'s measure, facing it, and with free
    # ground straight ahead
    cell = (math.floor(y / CELL_M), math.floor(x / CELL_M))
    start_cell = (math.floor(pose[1] / CELL_M), math.floor(pose[0] / CELL_M))
    assert x < 12.0
    assert dstar.cost_to_goal(cell) < dstar.cost_to_goal(start_cell)
    assert math.cos(yaw - math.atan2(goal[1] - y, goal[0] - x)) > 0.0
    ahead, _ = arc_costs_from(
        local, starts[-1][None, :], ArcSet(np.zeros(1), np.array([2.5])), BODY
    )
    assert np.isfinite(ahead[0, 0])
    assert math.hypot(x - pose[0], y - pose[1]) <= ManeuverParams().window_m * math.sqrt(2)


def test_unseen_ground_is_never_driven() -> None:
    """The same pocket with the room unseen: backing into it would be blind."""
    cost = _room_and_dead_end()
    local = LocalMap(cost, np.ones(cost.shape), (0.0, 0.0), CELL_M, 1.0)
    seen = np.ones(cost.shape, dtype=np.bool_)
    seen[:, :48] = False
    pose = (14.5, 10.25, 0.0)
    dstar = _dstar(cost, (3.0, 10.0), pose[:2])
    # the corridor alone is too narrow to turn in: no turn leaves it facing west
    assert plan_maneuver(local, seen, dstar, pose, ARCS, BODY) is None


def test_no_way_to_the_goal_is_no_turn() -> None:
    cost = _room_and_dead_end()
    cost[:, 47] = np.inf  # the room walled off from the corridor, the goal in the room
    local = LocalMap(cost, np.ones(cost.shape), (0.0, 0.0), CELL_M, 1.0)
    pose = (14.5, 10.25, 0.0)
    dstar = _dstar(cost, (3.0, 10.0), pose[:2])
    assert (
        plan_maneuver(local, np.ones(cost.shape, dtype=np.bool_), dstar, pose, ARCS, BODY) is None
    )


def test_every_turn_replayed_from_its_start_stays_on_free_seen_ground() -> None:
    """Seeded clutter: whatever turn the search returns, its segments driven from the
    start pose (as the rover drives them, not the poses the search kept) sweep only
    free, seen cells and end at the pose the search reports. A bin re-improved after
    its children were swept would break this."""
    rng = np.random.default_rng(11)
    checked = 0
    for trial in range(6):
        cost = np.ones((64, 64))  # 16 m square
        cost[rng.random(cost.shape) < 0.04] = np.inf
        cost = np.where(
            np.isinf(cost) | np.isinf(np.roll(cost, 1, 0)) | np.isinf(np.roll(cost, 1, 1)),
            np.inf,
            1.0,
        )  # rocks two cells across
        seen = rng.random(cost.shape) < 0.97
        local = LocalMap(cost, np.ones(cost.shape), (0.0, 0.0), CELL_M, 1.0)
        free = np.argwhere(np.isfinite(cost))
        r, c = free[rng.integers(len(free))]
        pose = ((c + 0.5) * CELL_M, (r + 0.5) * CELL_M, float(rng.uniform(-math.pi, math.pi)))
        gr, gc = free[rng.integers(len(free))]
        goal = ((gc + 0.5) * CELL_M, (gr + 0.5) * CELL_M)
        turn = plan_maneuver(local, seen, _dstar(cost, goal, pose[:2]), pose, ARCS, BODY)
        if turn is None:
            continue
        checked += 1
        walls = LocalMap(np.where(seen, cost, np.inf), np.ones(cost.shape), (0.0, 0.0), CELL_M)
        starts = _drive(pose, turn.segments)
        assert _swept_free(walls, starts, turn.segments), f"trial {trial}"
        # driven from the start, the segments end where the search says (1 um: float
        # sums of arc steps)
        end = starts[-1]
        want = np.array(turn.end_xy_yaw)
        assert np.allclose(end[:2], want[:2], atol=1e-6), f"trial {trial}"
        assert abs(math.remainder(end[2] - want[2], 2 * math.pi)) < 1e-6, f"trial {trial}"
    assert checked >= 3  # the draws give turns to check
