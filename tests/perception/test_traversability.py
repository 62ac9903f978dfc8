"""The traversability grid on synthetic point clouds with known truth: slopes either
side of 15 degrees, steps either side of 20 cm, fusion, optimism, rolling, exports."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from sunsync.datasets.errors import PerceptionConfigError
from sunsync.perception.traversability import (
    TerrainClass,
    TraversabilityMap,
    TraversabilityParams,
)

P = TraversabilityParams(size_m=8.0)


def ground(
    rng: np.random.Generator, slope_deg: float = 0.0, n: int = 40000, noise_m: float = 0.01
) -> np.ndarray:
    """Points on z = tan(slope) x over [-4, 4] x [-4, 4] with height noise."""
    x, y = rng.uniform(-4, 4, n), rng.uniform(-4, 4, n)
    z = math.tan(math.radians(slope_deg)) * x + noise_m * rng.standard_normal(n)
    return np.column_stack([x, y, z])


def centre_cells(m: TraversabilityMap, half_m: float = 2.0) -> np.ndarray:
    xx, yy = m.cell_centres_xy_m()
    return (np.abs(xx) < half_m) & (np.abs(yy) < half_m)


@pytest.mark.parametrize(("slope_deg", "impassable"), [(5.0, False), (12.0, False), (18.0, True)])
def test_slope_classified_and_measured(slope_deg: float, impassable: bool) -> None:
    m = TraversabilityMap(P, (0.0, 0.0))
    m.update(ground(np.random.default_rng(0), slope_deg))
    inner = centre_cells(m)
    # 1 cm height noise over ~500 points per 1 m patch: slope good to ~0.1 deg
    np.testing.assert_allclose(np.degrees(m.slope_rad[inner]), slope_deg, atol=0.3)
    assert bool(m.impassable[inner].all()) is impassable
    assert bool(m.impassable[inner].any()) is impassable


@pytest.mark.parametrize(("height_m", "impassable"), [(0.10, False), (0.30, True)])
def test_step_discontinuity(height_m: float, impassable: bool) -> None:
    pts = ground(np.random.default_rng(1))
    # a step through the middle of a row of cells (x = 0.125; one on a cell boundary
    # leaves two flat cells, which only the roughness sees: patch_fit)
    pts[pts[:, 0] > 0.125, 2] += height_m
    m = TraversabilityMap(P, (0.0, 0.0))
    m.update(pts)
    xx, yy = m.cell_centres_xy_m()
    at_step = (np.abs(xx) < 0.15) & (np.abs(yy) < 2.0)
    far = (np.abs(xx) > 1.5) & (np.abs(xx) < 3.0) & (np.abs(yy) < 2.0)
    assert bool(m.impassable[at_step].all()) is impassable
    assert not m.impassable[far].any()


def test_unseen_is_optimistic_and_certainty_grows_with_points() -> None:
    rng = np.random.default_rng(2)
    pts = ground(rng)
    pts = pts[pts[:, 0] < 0.0]  # only the west half is seen
    m = TraversabilityMap(P, (0.0, 0.0))
    m.update(pts[::20])
    sparse = m.certainty.copy()
    cost, cert = m.cost_and_certainty()
    xx, _ = m.cell_centres_xy_m()
    east = xx > 1.0
    assert (cert[east] == 0).all() and (cost[east] == P.min_cost).all()
    assert (m.classes()[east] == TerrainClass.UNSEEN).all()
    assert (cost >= P.min_cost).all()
    dense = TraversabilityMap(P, (0.0, 0.0))
    dense.update(pts)
    west = centre_cells(m) & (xx < -0.8)
    assert (dense.certainty[west] > sparse[west]).all()


def test_fusion_weights_by_certainty() -> None:
    """A flat frame seen densely, then a 10 deg frame seen sparsely: the fused slope
    lies between, nearer the dense frame, as the certainty-weighted mean."""
    rng = np.random.default_rng(3)
    m = TraversabilityMap(P, (0.0, 0.0))
    m.update(ground(rng, 0.0))
    c1 = m.certainty.copy()
    tilted = TraversabilityMap(P, (0.0, 0.0))
    sparse_pts = ground(rng, 10.0, n=4000)
    frame = tilted.update(sparse_pts)
    c2 = tilted.certainty.copy()
    m.update(sparse_pts)
    inner = centre_cells(m)
    expected = (c1 * 0.0 + c2 * frame.slope_rad) / (c1 + c2)
    np.testing.assert_allclose(m.slope_rad[inner], expected[inner], atol=0.01)
    assert (m.slope_rad[inner] < math.radians(5.0)).all()
    np.testing.assert_allclose(m.certainty, 1 - (1 - c1) * (1 - c2), atol=1e-12)


def test_fusion_averages_frames_up_to_its_cap_then_forgets() -> None:
    """Each frame weighs its certainty against the frames before it, up to
    fusion_max_weight of them: one 30 deg frame after ten flat ones (a mismatched
    frame) stays passable, where a running mean that weighs old and new alike would have
    read 15 deg; and after 40 flat frames, 20 frames at 30 deg (the ground changed)
    turn it impassable, where the uncapped mean would still read 10 deg."""
    rng = np.random.default_rng(12)
    flat = ground(rng, 0.0, n=8000)
    steep = ground(rng, 30.0, n=8000)
    m = TraversabilityMap(P, (0.0, 0.0))
    for _ in range(10):
        m.update(flat)
    m.update(steep)
    inner = centre_cells(m, 1.0)
    # full-certainty frames: 30 deg x 1 / 11 of the weight
    np.testing.assert_allclose(np.degrees(m.slope_rad[inner]), 30.0 / 11.0, atol=0.3)
    assert not m.impassable[inner].any()
    m = TraversabilityMap(P, (0.0, 0.0))
    for _ in range(40):
        m.update(flat)
    for _ in range(20):
        m.update(steep)
    w = P.fusion_max_weight  # 30 deg x (1 - (w / (w + 1))^20)
    expected_deg = 30.0 * (1.0 - (w / (w + 1.0)) ** 20)
    np.testing.assert_allclose(np.degrees(m.slope_rad[inner]), expected_deg, atol=0.3)
    assert m.impassable[inner].all()


def test_recentre_rolls_and_clears() -> None:
    m = TraversabilityMap(P, (0.0, 0.0))
    m.update(ground(np.random.default_rng(4), 18.0))
    xx, yy = m.cell_centres_xy_m()
    probe = (float(xx[20, 20]), float(yy[20, 20]))
    before = m.slope_rad[20, 20]
    cell = P.cell_m
    m.recentre((5 * cell + 0.01, -3 * cell + 0.01))  # 5 cells east, 3 south
    xx2, yy2 = m.cell_centres_xy_m()
    r, c = np.unravel_index(np.argmin(np.hypot(xx2 - probe[0], yy2 - probe[1])), xx2.shape)
    assert m.slope_rad[r, c] == before
    assert (m.certainty[:, -5:] == 0).all()  # scrolled in from the east: unseen


def test_occupancy_grids_follow_the_contract() -> None:
    m = TraversabilityMap(P, (0.0, 0.0))
    pts = ground(np.random.default_rng(5), 18.0)
    m.update(pts[pts[:, 1] < 0.0])
    trav, cert = m.occupancy_grids(123, "map")
    assert trav.cells.dtype == np.int8 and trav.cells.shape == m.shape
    assert trav.resolution_m == P.cell_m and trav.origin_position_m[:2] == m.origin_xy_m
    seen = m.certainty > 0
    assert (trav.cells[~seen] == -1).all() and (trav.cells[m.impassable] == 100).all()
    assert cert.cells.min() >= 0 and cert.cells.max() <= 100
    # row 0 at the origin's y: the seen (southern) half is in the low rows
    assert seen[: m.shape[0] // 3].any() and not seen[-m.shape[0] // 4 :].any()


def test_bad_parameters_are_named() -> None:
    with pytest.raises(PerceptionConfigError, match="patch_m"):
        TraversabilityMap(TraversabilityParams(patch_m=0.1), (0.0, 0.0))


def test_occupancy_grids_round_trip_through_a_bag(tmp_path: Path) -> None:
    from sunsync.datasets.bags import BagWriter, read_records

    m = TraversabilityMap(P, (0.0, 0.0))
    m.update(ground(np.random.default_rng(6), 18.0)[:20000])
    trav, cert = m.occupancy_grids(5_000_000_000)
    with BagWriter(tmp_path / "bag") as w:
        w.write("/traversability", trav)
        w.write("/traversability/certainty", cert)
    back = {topic: rec for topic, _, rec in read_records(tmp_path / "bag")}
    assert back["/traversability"].cells.tolist() == trav.cells.tolist()
    assert back["/traversability/certainty"].cells.tolist() == cert.cells.tolist()


def test_sigma_clipping_drops_floating_mismatches_but_keeps_steps() -> None:
    """Sparse stereo mismatches 1 m above flat ground (1 in 40 points) make cells look
    like steps; one pass of 2.5-sigma clipping per cell removes them, while a real
    30 cm step (half the points of its cells) survives the clipping."""
    rng = np.random.default_rng(8)
    pts = ground(rng)
    floating = rng.random(len(pts)) < 1 / 40
    pts[floating, 2] += 1.0
    raw = TraversabilityMap(replace(P, clip_sigma=1e9), (0.0, 0.0))
    raw.update(pts)
    clipped = TraversabilityMap(P, (0.0, 0.0))
    clipped.update(pts)
    inner = centre_cells(clipped)
    assert raw.impassable[inner].mean() > 0.9
    assert not clipped.impassable[inner].any()
    step = ground(rng)
    step[step[:, 0] > 0.125, 2] += 0.30  # through the middle of a row of cells
    m = TraversabilityMap(P, (0.0, 0.0))
    m.update(step)
    xx, yy = m.cell_centres_xy_m()
    assert m.impassable[(np.abs(xx) < 0.15) & (np.abs(yy) < 2.0)].all()


def test_easy_terrain_costs_the_minimum_and_moderate_terrain_rises_to_k() -> None:
    """Fig. 12's classes as costs: easy as cheap as unseen, moderate linear from the
    minimum at `moderate_above` to min + k at 1, impassable inf; slope alone sets t."""
    m = TraversabilityMap(P, (0.0, 0.0))
    t = np.linspace(0.0, 1.2, m.shape[0] * m.shape[1]).reshape(m.shape)
    m.slope_rad = t * P.max_slope_rad
    m.roughness_m = np.zeros(m.shape)
    m.step_m = np.zeros(m.shape)
    m.certainty = np.ones(m.shape)
    cost, _ = m.cost_and_certainty()
    easy = t < P.moderate_above
    assert easy.any() and (cost[easy] == P.min_cost).all()
    mid = (t >= P.moderate_above) & (t < 1.0 - 1e-9)
    want = P.min_cost + P.cost_per_traversability * (t - P.moderate_above) / (1 - P.moderate_above)
    np.testing.assert_allclose(cost[mid], want[mid], rtol=1e-12)
    assert np.isinf(cost[t >= 1.0 + 1e-9]).all()
