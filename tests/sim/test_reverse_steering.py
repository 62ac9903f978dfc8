"""Backing up with the passive axle (section 4.2: "the steering instability that must
be controlled in order to drive backwards"), in the physics world: the controller's
reverse gain holds the axle on a straight reverse begun from a full lock, and makes a
reverse arc trace its commanded radius. With the forward gain (0.5) as the reverse
gain the straight reverse ended at 4.2 deg and the 2.5 m reverse arc traced a 4.3 m
radius: both checks fail on it."""

import math

import numpy as np
import pytest
from sunsync.datasets.scenarios import load_scenario

from sunsync.sim_drive import DriveLeg, DriveOptions, DriveTrace, run_drive

pytestmark = pytest.mark.slow  # one short physics drive (~10 s)

BACK_MPS = 0.15  # the closed loop's reverse: half the 0.3 m/s drive


@pytest.fixture(scope="module")
def trace() -> DriveTrace:
    legs = [
        DriveLeg(2.5, 0.3, 10.0),  # a full left lock (~41 deg)
        DriveLeg(math.inf, -BACK_MPS, 16.0),  # straight back, 2.4 m
        DriveLeg(-2.5, -BACK_MPS, 20.0),  # a reverse arc, right, 3 m
    ]
    return run_drive(load_scenario("devon-2001"), legs, 3, DriveOptions())


def _second_half(trace: DriveTrace, leg: int) -> tuple[np.ndarray, float]:
    """True xy over the leg's second half, and that half's length."""
    idx = np.flatnonzero(trace.leg_index == leg)
    half = idx[len(idx) // 2 :]
    xy = trace.position_m[half, :2]
    length_m = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    return xy, length_m


def test_a_straight_reverse_from_full_lock_straightens_the_axle(trace: DriveTrace) -> None:
    idx = np.flatnonzero(trace.leg_index == 1)
    assert math.degrees(trace.axle_yaw_rad[idx[0]]) > 30.0  # it did start at a lock
    # 3 deg: the yaw encoder's noise and the ground's rocks swing the free axle by a
    # few degrees on a straight drive; with the forward gain it ended at 4.2 deg
    assert abs(math.degrees(trace.axle_yaw_rad[idx[-1]])) < 3.0


def test_a_reverse_arc_traces_its_curvature(trace: DriveTrace) -> None:
    xy, length_m = _second_half(trace, 2)
    assert length_m > 1.0
    # the circle through the second half's ends and middle: its radius
    a, b, c = xy[0], xy[len(xy) // 2], xy[-1]
    ab, bc, ca = (float(np.linalg.norm(u - v)) for u, v in ((a, b), (b, c), (c, a)))
    area2 = abs(float(np.cross(b - a, c - a)))
    radius_m = ab * bc * ca / (2.0 * area2)
    # 10 %: section 3.1.1 fits forward arcs to within 3 %; backwards the tyres scrub
    # more (assumed band); with the forward gain it traced 4.3 m
    assert abs(radius_m - 2.5) < 0.25
