"""D* path lengths against the Moving AI benchmark's optimal lengths (unit costs,
8-connected, diagonal sqrt 2, no corner cutting; /work/shared/data/README.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sunsync.datasets.movingai import map_for_scen, read_map, read_scen
from sunsync.navigation.dstar import DStarLite, path_cost

# .scen optimal lengths are printed with 8 decimals; 1e-6 cells is far above that rounding
# and far below the smallest difference between two distinct lengths (sqrt 2 - 1 ~ 0.41).
LENGTH_TOL = 1e-6


def check_rows(passable: np.ndarray, rows: list) -> None:
    cost = np.where(passable, 1.0, np.inf)
    for sc in rows:
        ds = DStarLite(cost, sc.goal, sc.start, cell_size_m=1.0, c_min=1.0)
        found = ds.cost_to_goal(sc.start)
        assert found == pytest.approx(sc.optimal_length, abs=LENGTH_TOL), sc
        cells = ds.path()
        assert tuple(cells[0]) == sc.start and tuple(cells[-1]) == sc.goal
        length = path_cost(cost, cells, 1.0)
        assert math.isfinite(length)  # every step a legal move without corner cutting
        assert length == pytest.approx(sc.optimal_length, abs=LENGTH_TOL), sc


@pytest.mark.parametrize("name", ["maze-32-32-4", "random-32-32-10", "room-32-32-4"])
def test_every_row_of_the_32x32_maps(shared_data, name: str) -> None:  # type: ignore[no-untyped-def]
    scen = shared_data("movingai", f"{name}.scen")
    rows = read_scen(scen)
    assert len(rows) > 100
    check_rows(read_map(map_for_scen(scen)), rows)


@pytest.mark.parametrize("name", ["Berlin_1_256", "den312d"])
def test_seeded_sample_of_the_large_maps(shared_data, name: str) -> None:  # type: ignore[no-untyped-def]
    scen = shared_data("movingai", f"{name}.scen")
    rows = read_scen(scen)
    rng = np.random.default_rng(2002)
    pick = rng.choice(len(rows), size=60, replace=False)
    # the longest rows too: they cross most of the map
    pick = np.union1d(pick, np.argsort([r.optimal_length for r in rows])[-5:])
    check_rows(read_map(map_for_scen(scen)), [rows[int(i)] for i in pick])


def test_gppc_scen_naming() -> None:
    from pathlib import Path

    assert map_for_scen(Path("/d/x.map.scen")) == Path("/d/x.map")
    assert map_for_scen(Path("/d/x.scen")) == Path("/d/x.map")
