"""The laser virtual bumper: envelope geometry against a slow sampled-arc reference,
and stop events for obstacles on and off the commanded arc."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sunsync.datasets.records import LaserScan
from sunsync.perception.bumper import (
    BumperParams,
    bumper_event,
    envelope_length_m,
    in_swept_arc,
    stopping_distance_m,
)


def scan_with(points_xy: list[tuple[float, float]], n: int = 721) -> LaserScan:
    """A 180 deg scan, max range everywhere except beams hitting the given points."""
    a0, inc = -math.pi / 2, math.pi / (n - 1)
    ranges = np.full(n, np.inf, dtype=np.float32)
    for x, y in points_xy:
        i = round((math.atan2(y, x) - a0) / inc)
        ranges[i] = min(ranges[i], math.hypot(x, y))
    empty = np.zeros(0, np.float32)
    return LaserScan(0, "laser", a0, a0 + inc * (n - 1), inc, 0.0, 0.1, 0.05, 30.0, ranges, empty)


def slow_in_arc(x: float, y: float, kappa: float, length: float, half_width: float) -> bool:
    """Sample the arc finely; inside if some sample within half_width is the nearest
    point of the arc to (x, y) laterally (distance measured square to the path)."""
    s = np.linspace(0.0, length, 20001)
    if abs(kappa) < 1e-9:
        px, py, hx, hy = s, np.zeros_like(s), np.ones_like(s), np.zeros_like(s)
    else:
        th = kappa * s
        px, py = np.sin(th) / kappa, (1 - np.cos(th)) / kappa
        hx, hy = np.cos(th), np.sin(th)
    along = (x - px) * hx + (y - py) * hy  # zero where (x, y) is square to the path
    i = np.flatnonzero(np.abs(along) < 1.5 * length / 20000 + 1e-12)
    return bool(len(i) and (np.hypot(x - px[i], y - py[i]) <= half_width).any())


@pytest.mark.parametrize("kappa", [0.0, 0.4, -0.4, 1.5])
def test_envelope_matches_sampled_arc(kappa: float) -> None:
    rng = np.random.default_rng(11)
    x, y = rng.uniform(-1.0, 3.0, 400), rng.uniform(-2.5, 2.5, 400)
    fast = in_swept_arc(x, y, kappa, 2.0, 0.6)
    slow = np.array([slow_in_arc(a, b, kappa, 2.0, 0.6) for a, b in zip(x, y, strict=True)])
    # points within a few mm of the boundary may differ by the reference's sampling
    assert (fast != slow).sum() <= 2
    assert fast.any() and not fast.all()


def test_stopping_distance() -> None:
    p = BumperParams()
    v = 0.3
    assert stopping_distance_m(v, p) == pytest.approx(v * 0.5 + v * v / (2 * 0.5))
    assert envelope_length_m(0.0, p) == pytest.approx(p.front_overhang_m + p.margin_m)


def test_obstacle_ahead_stops_and_is_reported() -> None:
    p = BumperParams()
    ev = bumper_event(scan_with([(0.6, 0.1), (5.0, 0.0)]), 0.3, 0.0, p)
    assert ev.stop
    assert ev.nearest_range_m == pytest.approx(math.hypot(0.6, 0.1), abs=1e-6)
    assert ev.nearest_bearing_rad == pytest.approx(math.atan2(0.1, 0.6), abs=math.pi / 720)


def test_obstacle_off_the_arc_or_beyond_does_not_stop() -> None:
    p = BumperParams()
    assert not bumper_event(scan_with([(0.6, 1.6)]), 0.3, 0.0, p).stop  # beside the path
    far = envelope_length_m(0.3, p) + 0.2
    ev = bumper_event(scan_with([(far, 0.0)]), 0.3, 0.0, p)
    assert not ev.stop and ev.nearest_range_m is None


def test_turning_arc_sweeps_a_different_region() -> None:
    p = BumperParams(half_width_m=0.2, margin_m=0.1, front_overhang_m=1.0)  # 1.34 m long
    v, radius = 0.3, 1.0
    th = 1.2 / radius  # 1.2 m along a left arc of 1 m radius; 0.9 m off the right arc
    pt = (radius * math.sin(th), radius * (1 - math.cos(th)))
    ev_left = bumper_event(scan_with([pt]), v, v / radius, p)
    ev_right = bumper_event(scan_with([pt]), v, -v / radius, p)
    assert ev_left.stop and not ev_right.stop


def test_reversing_and_empty_scans_do_not_stop() -> None:
    p = BumperParams()
    assert not bumper_event(scan_with([(0.5, 0.0)]), -0.2, 0.0, p).stop
    assert not bumper_event(scan_with([]), 0.3, 0.0, p).stop
