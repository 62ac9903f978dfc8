"""The navigation cycle in closed loop on a map built from a known ground truth (a
stand-in for perception's map: the true obstacles, fully certain), driving the
commanded arcs exactly: it reaches the goal around a wall without touching it."""

import math

import numpy as np
from sunsync.navigation.arcs import ArcSet, Footprint, LocalMap, arc_poses
from sunsync.navigation.cycle import CYCLE_HZ, Pose2D, navigation_cycle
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
