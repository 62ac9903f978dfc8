"""Steering arcs: geometry, the footprint sweep against a slow reference, and the
cost rules (inf through seen impassable cells, optimism for unseen ones)."""

import math

import numpy as np
import pytest
from sunsync.navigation.arcs import ArcSet, Footprint, LocalMap, arc_costs, arc_poses

FOOT = Footprint(length_m=3.0, width_m=1.8, center_x_m=0.3)


def _slow_arc_cost(
    local: LocalMap,
    x: float,
    y: float,
    yaw: float,
    k: float,
    length: float,
    samples: int,
    pts: np.ndarray,
) -> float:
    """One arc, point by point: the obvious loops over samples and footprint points."""
    eff = local.effective_cost()
    total = 0.0
    for i in range(1, samples + 1):
        s = length * i / samples
        if abs(k) < 1e-9:
            px, py, pyaw = x + s * math.cos(yaw), y + s * math.sin(yaw), yaw
        else:
            px = x + (math.sin(yaw + k * s) - math.sin(yaw)) / k
            py = y + (math.cos(yaw) - math.cos(yaw + k * s)) / k
            pyaw = yaw + k * s
        worst = 0.0
        for fx, fy in pts:
            wx = px + math.cos(pyaw) * fx - math.sin(pyaw) * fy
            wy = py + math.sin(pyaw) * fx + math.cos(pyaw) * fy
            c = math.floor((wx - local.origin_xy_m[0]) / local.cell_m)
            r = math.floor((wy - local.origin_xy_m[1]) / local.cell_m)
            inside = 0 <= r < eff.shape[0] and 0 <= c < eff.shape[1]
            worst = max(worst, eff[r, c] if inside else local.c_min)
        total += worst * length / samples
    return total


def test_sweep_matches_a_slow_reference_on_a_random_map() -> None:
    rng = np.random.default_rng(7)
    cost = 1.0 + 3.0 * rng.random((40, 40))
    cost[rng.random((40, 40)) < 0.03] = np.inf
    certainty = rng.random((40, 40))
    certainty[rng.random((40, 40)) < 0.2] = 0.0
    local = LocalMap(cost, certainty, (-8.0, -8.0), 0.4)
    arcs = ArcSet.default(lengths_m=(2.0, 4.0))
    fast, _ = arc_costs(local, 0.3, -0.2, 0.4, arcs, FOOT)
    samples = int(np.ceil(arcs.length_m.max() / 0.2))
    pts = FOOT.points(0.2)
    for k, length, got in zip(arcs.curvature_1pm, arcs.length_m, fast, strict=True):
        want = _slow_arc_cost(local, 0.3, -0.2, 0.4, k, length, samples, pts)
        if math.isinf(want):
            assert math.isinf(got)
        else:
            assert got == pytest.approx(want, rel=1e-12)  # same arithmetic, other order


def test_uniform_terrain_costs_its_cost_times_length() -> None:
    local = LocalMap(np.full((60, 60), 2.5), np.ones((60, 60)), (-12.0, -12.0), 0.4)
    arcs = ArcSet.default(lengths_m=(5.0,))
    cost, _ = arc_costs(local, 0.0, 0.0, 1.0, arcs, FOOT)
    np.testing.assert_allclose(cost, 2.5 * 5.0, rtol=1e-12)  # worst cell is 2.5 everywhere


def test_seen_impassable_is_infinite_unseen_is_optimistic() -> None:
    cost = np.ones((50, 50))
    cost[25:27, 36:38] = np.inf  # a rock 4.4 m ahead of base_link, on its centre line
    straight = ArcSet(np.array([0.0, 1 / 2.5]), np.array([4.0, 4.0]))
    seen = LocalMap(cost, np.ones_like(cost), (-10.0, -10.0), 0.4)
    got, _ = arc_costs(seen, 0.0, 0.2, 0.0, straight, FOOT)
    assert math.isinf(got[0])  # straight through the rock
    assert math.isfinite(got[1])  # the 2.5 m left turn clears it
    unseen = LocalMap(cost, np.zeros_like(cost), (-10.0, -10.0), 0.4)
    got, _ = arc_costs(unseen, 0.0, 0.2, 0.0, straight, FOOT)
    assert got[0] == pytest.approx(4.0)  # unseen: c_min = 1 per metre (section 2.9)


def test_arc_end_lies_on_its_circle_of_radius_r_robot() -> None:
    arcs = ArcSet.default(radii_m=(2.5, 10.0), lengths_m=(3.0,))
    ends = arc_poses(1.0, 2.0, 0.3, arcs, 10)[:, -1]
    for k, (x, y, yaw) in zip(arcs.curvature_1pm, ends, strict=True):
        if k == 0:
            assert math.hypot(x - 1.0, y - 2.0) == pytest.approx(3.0)
            continue
        r = 1 / k  # centre is r to the left of the start heading
        cx, cy = 1.0 - r * math.sin(0.3), 2.0 + r * math.cos(0.3)
        assert math.hypot(x - cx, y - cy) == pytest.approx(abs(r), abs=1e-9)
        assert yaw == pytest.approx(0.3 + 3.0 * k)


def test_radius_below_the_minimum_is_refused() -> None:
    with pytest.raises(ValueError, match=r"2\.5 m minimum"):
        ArcSet.default(radii_m=(2.0, 5.0))
