"""D* Lite against a from-scratch heapq Dijkstra (dstar_reference.py) after
every update of seeded random sequences, plus hand-checked corner cases."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from dstar_reference import dijkstra_to_goal, neighbours
from sunsync.datasets.errors import InfeasiblePlan
from sunsync.navigation.dstar import CostGridError, DStarLite, path_cost
from sunsync.navigation.grid_dijkstra import dijkstra_to_goal as fast_dijkstra

# Costs here are at most a few hundred (cost units x m); float sums along ~100-step paths
# differ by ~1e-13 between summation orders, so 1e-9 is exact up to rounding.
EXACT = 1e-9
SQ2 = math.sqrt(2.0)
CELL_M = 0.4


def assert_exact(actual: object, expected: object) -> None:
    # assert_allclose treats inf as equal to inf at the same place, as we want
    np.testing.assert_allclose(actual, expected, rtol=0.0, atol=EXACT)


def check_path(ds: DStarLite, cost: np.ndarray, start: tuple[int, int], ref: np.ndarray) -> None:
    """A path exists iff the reference reaches start; it is a valid chain of edges from
    start to the goal whose cost is the reference distance."""
    if math.isinf(ref[start]):
        with pytest.raises(InfeasiblePlan, match="no path from cell"):
            ds.path(start)
        return
    cells = ds.path(start)
    assert tuple(cells[0]) == start and tuple(cells[-1]) == ds.goal
    total = 0.0
    for a, b in itertools.pairwise(cells):
        w = dict(neighbours(cost, int(a[0]), int(a[1]), CELL_M)).get((int(b[0]), int(b[1])))
        assert w is not None, f"path step {tuple(a)} -> {tuple(b)} is not an edge"
        total += w
    assert_exact(total, ref[start])
    assert_exact(path_cost(cost, cells, CELL_M), ref[start])


def random_grid(rng: np.random.Generator, c_min: float) -> np.ndarray:
    """Random costs, random walls, a one-cell wall with one-cell gaps, and a diagonal
    'gap' (two cells touching at a corner) that must NOT be passable."""
    rows, cols = int(rng.integers(20, 41)), int(rng.integers(20, 41))
    cost = c_min * rng.uniform(1.0, 6.0, (rows, cols))
    cost[rng.random((rows, cols)) < rng.uniform(0.05, 0.25)] = np.inf
    wall_c = int(rng.integers(3, cols - 3))
    cost[:, wall_c] = np.inf
    for r in rng.choice(rows, size=2, replace=False):
        cost[r, wall_c] = c_min  # one-cell gap
    r = int(rng.integers(2, rows - 2))
    # a diagonal gap in a horizontal one-cell wall: the wall steps down one row
    cost[r, : wall_c // 2] = np.inf
    cost[r + 1, wall_c // 2 : wall_c] = np.inf
    cost[r, wall_c // 2] = c_min if rng.random() < 0.5 else np.inf
    return cost


def random_passable(rng: np.random.Generator, cost: np.ndarray) -> tuple[int, int]:
    free = np.argwhere(np.isfinite(cost))
    r, c = free[rng.integers(len(free))]
    return int(r), int(c)


def random_update(
    rng: np.random.Generator, cost: np.ndarray, ds: DStarLite, c_min: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A batch of cell changes: walls appearing (some on the current path), walls
    vanishing, terrain getting costlier or cheaper."""
    rows, cols = cost.shape
    kind = rng.integers(5)
    n = int(rng.integers(1, 12))
    if kind == 0:  # block cells of the current path (the hard case for D*)
        try:
            p = ds.path()
        except InfeasiblePlan:
            p = np.argwhere(np.isfinite(cost))
        pick = p[rng.integers(len(p), size=min(n, len(p)))]
        r, c = pick[:, 0], pick[:, 1]
        v = np.full(len(r), np.inf)
    else:
        if kind == 4:  # a square patch (one cell up to 5 x 5)
            k = int(rng.integers(1, 6))
            r0, c0 = int(rng.integers(0, rows - k + 1)), int(rng.integers(0, cols - k + 1))
            rr, cc = np.mgrid[r0 : r0 + k, c0 : c0 + k]
            r, c = rr.ravel(), cc.ravel()
        else:
            r, c = rng.integers(0, rows, n), rng.integers(0, cols, n)
        old = cost[r, c]
        if kind == 1:  # walls appear
            v = np.full(len(r), np.inf)
        elif kind == 2:  # walls vanish / terrain changes to a random cost
            v = c_min * rng.uniform(1.0, 6.0, len(r))
        else:  # costlier or cheaper by a factor, clipped to c_min; inf stays inf
            f = rng.choice([0.3, 0.7, 1.5, 3.0], size=len(r))
            v = np.maximum(old * f, c_min)
            v[rng.random(len(r)) < 0.2] = c_min
    return r, c, v


@pytest.mark.parametrize("seed", range(40))
def test_every_query_equals_dijkstra_over_random_updates(seed: int) -> None:
    rng = np.random.default_rng(seed)
    c_min = float(rng.choice([1.0, 0.5, 2.0]))
    cost = random_grid(rng, c_min)
    goal, start = random_passable(rng, cost), random_passable(rng, cost)
    if rng.random() < 0.2:
        cost[goal] = np.inf  # an impassable goal: nothing reaches it but itself
    ds = DStarLite(cost, goal, start, cell_size_m=CELL_M, c_min=c_min)
    rows, cols = cost.shape
    all_r, all_c = np.divmod(np.arange(rows * cols), cols)
    for step in range(25):
        ref = dijkstra_to_goal(cost, goal, CELL_M)
        assert_exact(ds.cost_to_goal(start), ref[start])
        check_path(ds, cost, start, ref)
        qr, qc = rng.integers(0, rows, 6), rng.integers(0, cols, 6)
        assert_exact(ds.costs_to_goal(qr, qc), ref[qr, qc])
        if step % 6 == 5:  # sometimes every cell: exercises whole-grid consistency
            assert_exact(ds.costs_to_goal(all_r, all_c).reshape(rows, cols), ref)
        # the start moves: along the path (a few cells) or jumps anywhere
        if rng.random() < 0.6:
            if math.isfinite(ref[start]):
                p = ds.path()
                start = tuple(int(x) for x in p[min(int(rng.integers(1, 4)), len(p) - 1)])
        else:
            start = random_passable(rng, cost)
        ds.move_start(start)
        r, c, v = random_update(rng, cost, ds, c_min)
        cost[r, c] = v
        ds.update_cells(r, c, v)
        assert np.array_equal(ds.costs, cost)
    ref = dijkstra_to_goal(cost, goal, CELL_M)
    assert_exact(ds.costs_to_goal(all_r, all_c).reshape(rows, cols), ref)


def test_one_cell_gap_in_one_cell_wall_is_passable() -> None:
    # public D* implementations have reported "no path" here
    cost = np.ones((7, 7))
    cost[:, 3] = np.inf
    cost[5, 3] = 1.0
    ds = DStarLite(cost, goal=(0, 6), start=(0, 0), cell_size_m=1.0, c_min=1.0)
    # By hand: the gap (5, 3) can only be entered straight from (5, 2) and left to (5, 4)
    # (a diagonal into it has the wall as a side cell). (0, 0) -> (5, 2) is 2 diagonals and
    # 3 straight steps, (5, 4) -> (0, 6) the same, plus the 2 straight steps through the gap.
    expected = 4 * SQ2 + 6 + 2
    assert ds.cost_to_goal((0, 0)) == pytest.approx(expected, abs=EXACT)
    cells = ds.path()
    assert any(tuple(c) == (5, 3) for c in cells)
    assert path_cost(cost, cells, 1.0) == pytest.approx(expected, abs=EXACT)


def test_diagonal_gap_is_not_passable_and_opening_it_is_seen() -> None:
    # wall cells (r, 3) for r < 3 and (r, 4) for r >= 3: only a corner joins the halves
    cost = np.ones((6, 8))
    cost[:3, 3] = np.inf
    cost[3:, 4] = np.inf
    ds = DStarLite(cost, goal=(5, 7), start=(0, 0), cell_size_m=0.5, c_min=1.0)
    assert ds.cost_to_goal((0, 0)) == math.inf
    assert ds.cost_to_goal((5, 7)) == 0.0
    with pytest.raises(InfeasiblePlan, match=r"no path from cell \(0, 0\)"):
        ds.path()
    ds.update_cells([2], [3], [1.0])  # open the wall beside the corner
    ref = dijkstra_to_goal(ds.costs, (5, 7), 0.5)
    assert math.isfinite(ref[0, 0])
    assert ds.cost_to_goal((0, 0)) == pytest.approx(ref[0, 0], abs=EXACT)
    ds.update_cells([2], [3], [np.inf])  # and close it again: back to unreachable
    assert ds.cost_to_goal((0, 0)) == math.inf


def test_settled_queries_and_far_changes_need_no_search() -> None:
    cost = np.ones((60, 60))
    ds = DStarLite(cost, goal=(30, 50), start=(30, 10), cell_size_m=1.0, c_min=1.0)
    assert ds.cost_to_goal((30, 10)) == pytest.approx(40.0, abs=EXACT)
    first = ds.expansions
    assert 0 < first < 60 * 60 // 4  # focused: a thin band around the straight line
    assert ds.cost_to_goal((30, 10)) == pytest.approx(40.0, abs=EXACT)
    ds.update_cells([0, 59], [0, 59], [np.inf, 5.0])  # corners never reached by the search
    assert ds.cost_to_goal((30, 10)) == pytest.approx(40.0, abs=EXACT)
    assert ds.expansions == first


def test_cost_increase_on_path_costs_less_than_a_new_search() -> None:
    rng = np.random.default_rng(7)
    cost = rng.uniform(1.0, 3.0, (80, 80))
    ds = DStarLite(cost, goal=(40, 79), start=(40, 0), cell_size_m=1.0, c_min=1.0)
    ds.cost_to_goal((40, 0))
    first = ds.expansions
    p = ds.path()
    ds.move_start(tuple(p[3]))
    near = p[6:9]
    ds.update_cells(near[:, 0], near[:, 1], np.inf)
    cost[near[:, 0], near[:, 1]] = np.inf
    ref = dijkstra_to_goal(cost, (40, 79), 1.0)
    assert ds.cost_to_goal(tuple(p[3])) == pytest.approx(ref[tuple(p[3])], abs=EXACT)
    assert ds.expansions - first < first / 2


def test_numba_dijkstra_matches_reference() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        cost = random_grid(rng, 1.0)
        goal = random_passable(rng, cost)
        assert_exact(fast_dijkstra(cost, goal, CELL_M), dijkstra_to_goal(cost, goal, CELL_M))


def test_bad_inputs_raise_with_the_fix() -> None:
    ok = np.ones((4, 4))
    with pytest.raises(CostGridError, match=r"cell \(1, 2\) has cost 0.5.*c_min = 1.0"):
        bad = ok.copy()
        bad[1, 2] = 0.5
        DStarLite(bad, (0, 0), (3, 3), cell_size_m=1.0, c_min=1.0)
    with pytest.raises(CostGridError, match="nan"):
        bad = ok.copy()
        bad[0, 1] = np.nan
        DStarLite(bad, (0, 0), (3, 3), cell_size_m=1.0, c_min=1.0)
    with pytest.raises(CostGridError, match=r"goal cell \(4, 0\) lies outside the 4 x 4 grid"):
        DStarLite(ok, (4, 0), (3, 3), cell_size_m=1.0, c_min=1.0)
    with pytest.raises(CostGridError, match=r"c_min = 0\.0"):
        DStarLite(ok, (0, 0), (3, 3), cell_size_m=1.0, c_min=0.0)
    ds = DStarLite(ok, (0, 0), (3, 3), cell_size_m=1.0, c_min=1.0)
    with pytest.raises(CostGridError, match="update_cells new_costs"):
        ds.update_cells([1], [1], [-np.inf])
    with pytest.raises(CostGridError, match=r"cell \(1, -1\) lies outside"):
        ds.update_cells([1], [-1], [2.0])
    with pytest.raises(CostGridError, match="outside"):
        ds.move_start((0, 9))


@pytest.mark.parametrize("seed", range(100, 110))
def test_far_start_jumps_keep_answers_exact(seed: int) -> None:
    # long start moves make many queued keys stale: k_m must keep them lower bounds
    rng = np.random.default_rng(seed)
    cost = random_grid(rng, 1.0)
    goal = random_passable(rng, cost)
    start = random_passable(rng, cost)
    ds = DStarLite(cost, goal, start, cell_size_m=CELL_M, c_min=1.0)
    for _ in range(15):
        ds.cost_to_goal(start)
        start = random_passable(rng, cost)
        ds.move_start(start)
        r, c, v = random_update(rng, cost, ds, 1.0)
        cost[r, c] = v
        ds.update_cells(r, c, v)
        ref = dijkstra_to_goal(cost, goal, CELL_M)
        assert_exact(ds.cost_to_goal(start), ref[start])
        qr, qc = rng.integers(0, cost.shape[0], 3), rng.integers(0, cost.shape[1], 3)
        assert_exact(ds.costs_to_goal(qr, qc), ref[qr, qc])


def test_next_cells_are_each_paths_second_cell() -> None:
    """`next_cells` is one step of `path`, for many cells at once; none at the goal or
    where the goal cannot be reached."""
    rng = np.random.default_rng(21)
    cost = rng.uniform(1.0, 4.0, (30, 40))
    cost[rng.random(cost.shape) < 0.2] = np.inf
    cost[5, 5] = 1.0
    cost[0:3, 0:3] = np.inf
    cost[1, 1] = 1.0  # boxed in: cannot reach the goal
    dstar = DStarLite(cost, (5, 5), (20, 30), cell_size_m=0.25, c_min=1.0)
    free = np.argwhere(np.isfinite(cost))
    got = dstar.next_cells(free[:, 0], free[:, 1])
    for (r, c), nxt in zip(free, got, strict=True):
        if (r, c) == (5, 5) or math.isinf(dstar.cost_to_goal((int(r), int(c)))):
            assert tuple(nxt) == (-1, -1)
        else:
            assert tuple(nxt) == tuple(dstar.path((int(r), int(c)))[1])
    assert tuple(got[np.flatnonzero((free == (1, 1)).all(axis=1))[0]]) == (-1, -1)
