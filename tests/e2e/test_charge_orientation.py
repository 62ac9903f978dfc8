"""Before a charge the physics rover turns its fixed panel to the plan's charge heading
by driving a short leg that way (`PhysicsMission._orient`); the decision on a stand-in
mission whose leg only records its target."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sunsync import physics_mission as pm
from sunsync.physics_mission import (
    ORIENT_EVERY_S,
    ORIENT_M,
    ORIENT_RADIUS_M,
    ORIENT_TRIES,
    PhysicsMission,
    orientation_target,
)

NS = 1_000_000_000
NODE = (10.0, 20.0)  # the charge node the stand-in rover waits at


def _mission(rover_yaw_rad: float, charge_yaw_rad: float, action: str = "charge") -> PhysicsMission:
    """At (10, 20) facing `rover_yaw_rad`; the plan stays (`action`) from 0 to 3600 s at
    `charge_yaw_rad`."""
    T = np.eye(4)
    c, s = math.cos(rover_yaw_rad), math.sin(rover_yaw_rad)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = [10.0, 20.0]
    plan = SimpleNamespace(
        t_ns=np.array([0, 1200, 2400, 3600]) * NS,
        yaw_rad=np.full(4, charge_yaw_rad),
        actions=np.full(4, action),
    )
    m = PhysicsMission.__new__(PhysicsMission)
    m.loop = SimpleNamespace(estimated_T_map_base=lambda: T)  # type: ignore[assignment]
    m.onboard = SimpleNamespace(executive=SimpleNamespace(plan=plan))  # type: ignore[assignment]
    m.orienting, m.oriented_ns, m.oriented_at, m.orient_tries = False, None, None, 0
    m.legs_driven = []  # type: ignore[attr-defined]
    m._leg = lambda target: m.legs_driven.append((target, m.orienting)) or {}  # type: ignore[attr-defined,method-assign,func-returns-value]
    return m


def test_the_target_lies_along_the_heading_beyond_the_turn() -> None:
    # a quarter turn left from facing east on R: the turn ends R east and R north, facing
    # north; the target is ORIENT_M further north
    x, y = orientation_target((0.0, 0.0), 0.0, math.pi / 2)
    assert (x, y) == pytest.approx((ORIENT_RADIUS_M, ORIENT_RADIUS_M + ORIENT_M), abs=1e-9)
    # a half turn right from facing north: the turn ends 2R east, facing south
    x, y = orientation_target((1.0, 2.0), math.pi / 2, -math.pi)
    assert (x, y) == pytest.approx((1.0 + 2 * ORIENT_RADIUS_M, 2.0 - ORIENT_M), abs=1e-9)


def test_a_rover_facing_away_drives_toward_the_charge_heading() -> None:
    m = _mission(rover_yaw_rad=0.0, charge_yaw_rad=math.radians(90.0))
    assert m._orient(0, 3600 * NS, NODE)
    ((target, orienting),) = m.legs_driven  # type: ignore[attr-defined]
    # the target of the quarter turn left, driven as an orientation leg (the hook lets it
    # run through the wait)
    expected = orientation_target((10.0, 20.0), 0.0, math.pi / 2)
    assert target == pytest.approx(expected, abs=1e-9)
    assert orienting and not m.orienting
    # ORIENT_TRIES legs per ORIENT_EVERY_S: a rover that cannot line up does not circle
    for _ in range(ORIENT_TRIES - 1):
        assert m._orient(NS, 3600 * NS, NODE)
    assert not m._orient(round(ORIENT_EVERY_S * NS) - 1, 3600 * NS, NODE)
    assert m._orient(round(ORIENT_EVERY_S * NS), 3600 * NS, NODE)
    assert len(m.legs_driven) == ORIENT_TRIES + 1  # type: ignore[attr-defined]


def test_each_charge_node_has_its_own_tries() -> None:
    """The next charge node, minutes later, may orient again: the plan makes many short
    charges a few minutes apart, and the tries only stop circling at one of them."""
    m = _mission(rover_yaw_rad=0.0, charge_yaw_rad=math.radians(90.0))
    for _ in range(ORIENT_TRIES):
        assert m._orient(0, 3600 * NS, NODE)
    assert not m._orient(NS, 3600 * NS, NODE)
    assert m._orient(300 * NS, 3600 * NS, (45.0, 20.0))
    assert len(m.legs_driven) == ORIENT_TRIES + 1  # type: ignore[attr-defined]


def test_a_rover_near_the_charge_heading_stays_put() -> None:
    near = pm.ORIENT_TOL_RAD - math.radians(1.0)
    m = _mission(rover_yaw_rad=math.radians(170.0), charge_yaw_rad=math.radians(170.0) + near)
    assert not m._orient(0, 3600 * NS, NODE)
    m = _mission(rover_yaw_rad=math.radians(179.0), charge_yaw_rad=math.radians(-179.0))
    assert not m._orient(0, 3600 * NS, NODE)  # 2 deg across the +-180 seam
    assert m.legs_driven == []  # type: ignore[attr-defined]


def test_a_wait_does_not_turn() -> None:
    """TEMPEST's Wait counts the diffuse light only and keeps the arrival heading: the
    rover stays as it stands, however far its panel is off the Sun."""
    m = _mission(rover_yaw_rad=0.0, charge_yaw_rad=math.radians(90.0), action="wait")
    assert not m._orient(0, 3600 * NS, NODE)
    assert m.legs_driven == []  # type: ignore[attr-defined]
