"""A route node the physics rover cannot reach in MAX_LEG_TRIES legs: an intermediate
node is given up and the next leg drives beyond it; a goal ends the mission as stuck
(`PhysicsMission._give_up`, `_beyond_passed`), on a stand-in mission."""

from types import SimpleNamespace

import numpy as np

from sunsync.physics_mission import PhysicsMission


def _mission() -> PhysicsMission:
    """A route of four nodes 25 m apart along x; nodes 2 and 3 are goals."""
    route = SimpleNamespace(
        xy_m=np.array([[0.0, 0.0], [25.0, 0.0], [50.0, 0.0], [75.0, 0.0]]),
        goal_node=np.array([2, 3]),
    )
    m = PhysicsMission.__new__(PhysicsMission)
    m.onboard = SimpleNamespace(executive=SimpleNamespace(route=route, node=0))  # type: ignore[assignment]
    m.passed = set()
    return m


def test_an_intermediate_node_is_given_up_and_the_next_leg_goes_beyond_it() -> None:
    m = _mission()
    assert not m._give_up((25.0, 0.0))
    assert m._beyond_passed((25.0, 0.0)) == (50.0, 0.0)


def test_a_goal_that_cannot_be_reached_ends_the_mission() -> None:
    m = _mission()
    assert m._give_up((50.0, 0.0))
    assert m.passed == set()  # not passed: the mission stops there
