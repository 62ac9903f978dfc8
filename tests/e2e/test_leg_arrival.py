"""Which legs of a physics mission may end short of their route node: only at a node
the plan drives straight through (TEMPEST's nodes are 25 m cell centres); a stop, a
goal or a point off the route keeps the closed loop's goal radius."""

import numpy as np
from sunsync.navigation.executive import Route
from sunsync.planning.plan import Plan

from sunsync.physics_mission import WAYPOINT_M, leg_arrival_m

NS = 1_000_000_000


def _route() -> Route:
    """East through the goal (25, 0), a 300 s charge at (50, 0), north through (50, 25)
    to the final goal (50, 50) (goal samples 1 and 5)."""
    t = np.array([0, 100, 200, 500, 600, 700]) * NS
    xy = np.array([[0.0, 0.0], [25.0, 0.0], [50.0, 0.0], [50.0, 0.0], [50.0, 25.0], [50.0, 50.0]])
    speed = np.array([0.25, 0.25, 0.0, 0.25, 0.25, 0.0])
    energy = np.full(6, 300.0)
    plan = Plan("legs", t, xy, np.zeros(6), speed, energy, energy * 0, energy * 0,
                np.array([1, 5]), 100.0)  # fmt: skip
    return Route.of(plan)


def test_only_nodes_driven_straight_through_end_short() -> None:
    r = _route()
    assert r.xy_m.tolist() == [[0, 0], [25, 0], [50, 0], [50, 25], [50, 50]]
    assert leg_arrival_m(r, 0, (25.0, 0.0)) is None  # a goal, though driven through
    assert leg_arrival_m(r, 1, (50.0, 0.0)) is None  # a stop
    assert leg_arrival_m(r, 2, (50.0, 25.0)) == WAYPOINT_M  # driven straight through
    assert leg_arrival_m(r, 3, (50.0, 50.0)) is None  # the final goal
    assert leg_arrival_m(r, 0, (12.0, 3.0)) is None  # off the route (an orientation leg)
    assert leg_arrival_m(r, 3, (50.0, 25.0)) is None  # not after the executive's node
