"""Shadows: the numba line sweep against the brute-force ray march, analytic
cases (a step's shadow length, flat ground, the curvature drop) and the edge
models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from sunsync.datasets.bodies import BODY_CONSTANTS, Body
from sunsync.datasets.lighting import (
    EdgeModel,
    LightingError,
    brute_force_shadows,
    sweep_shadows,
)
from sunsync.datasets.lighting.compute import unreliable_cells
from sunsync.datasets.terrain import Dem, SyntheticTerrainSpec, local_crs, synthetic_polar_terrain

LAT, LON = 75.38, -89.68


def _sun(azimuth_deg: float, elevation_deg: float) -> NDArray[np.float64]:
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.cos(e) * math.sin(a), math.cos(e) * math.cos(a), math.sin(e)])


def _dem(z: NDArray[np.float64], cell_m: float, body: Body = Body.EARTH) -> Dem:
    rows, cols = z.shape
    return Dem(
        elevation_m=z,
        cell_size_m=cell_m,
        origin_xy_m=(-(cols // 2) * cell_m, -(rows // 2) * cell_m),
        crs_wkt=local_crs(body, LAT, LON).to_wkt(),
        nodata=np.zeros(z.shape, dtype=bool),
    )


def _fast(dem: Dem, sun: NDArray[np.float64], edge: EdgeModel, body: Body) -> NDArray[np.bool_]:
    rows, cols = dem.shape
    bounds = np.array([[0, rows, 0, cols]])
    return sweep_shadows(dem, sun[None, None, :], bounds, edge, body)[0]


def _at_shadow_edge(shadow: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Cells with an 8-neighbour in the other state."""
    rows, cols = shadow.shape
    padded = np.pad(shadow, 1, mode="edge")
    edge = np.zeros_like(shadow)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            edge |= padded[1 + di : 1 + di + rows, 1 + dj : 1 + dj + cols] != shadow
    return edge


def _synthetic_64(seed: int) -> Dem:
    # 65 x 65 cells of 10 m: the default spec's features scaled to a 640 m map
    # (8 m of relief, a 20 m promontory, 60 m gullies 6 m deep).
    spec = SyntheticTerrainSpec(
        size_m=640.0,
        cell_size_m=10.0,
        relief_m=8.0,
        promontory_xy_m=(-150.0, 150.0),
        promontory_radius_m=150.0,
        promontory_height_m=20.0,
        gully_width_m=60.0,
    )
    return synthetic_polar_terrain(spec, np.random.default_rng(seed), Body.EARTH, LAT, LON).dem


def _ridge() -> Dem:
    # A hand-made oblique ridge (Gaussian profile, 25 m high, 60 m wide) on a
    # gentle tilt, with a notch, on 64 x 64 cells of 10 m.
    n = 64
    x, y = np.meshgrid(np.arange(n) * 10.0, np.arange(n) * 10.0)
    along = (x - 320.0) * math.cos(0.5) + (y - 320.0) * math.sin(0.5)
    across = -(x - 320.0) * math.sin(0.5) + (y - 320.0) * math.cos(0.5)
    notch = 1.0 - 0.6 * np.exp(-((along / 40.0) ** 2))
    z = 25.0 * np.exp(-((across / 60.0) ** 2)) * notch + 0.01 * x
    return _dem(z, 10.0)


SUNS = [(az, el) for az in (0.0, 37.0, 90.0, 151.0, 200.0, 243.0, 315.0) for el in (3.0, 5.0, 10.0)]


@pytest.mark.parametrize("terrain", ["synthetic-1", "synthetic-2", "ridge"])
def test_sweep_matches_brute_force(terrain: str) -> None:
    dem = _ridge() if terrain == "ridge" else _synthetic_64(int(terrain[-1]))
    edge = EdgeModel("flat")
    for az, el in [*SUNS, (75.0, 30.0)]:
        sun = _sun(az, el)
        fast = _fast(dem, sun, edge, Body.EARTH)
        reference = brute_force_shadows(dem, sun, edge, Body.EARTH)
        differ = fast != reference
        # The two sample the terrain differently (lattice vs half-cell ray
        # steps), so they may disagree only where the shadow edge passes.
        assert differ.mean() <= 0.005, (terrain, az, el, differ.mean())
        assert not (differ & ~_at_shadow_edge(reference)).any(), (terrain, az, el)
    # The cases are not trivial: the low Sun shadows a fair part of the map.
    assert brute_force_shadows(dem, _sun(37.0, 3.0), edge, Body.EARTH).mean() > 0.05


def test_sweep_matches_brute_force_on_the_moon_with_margin_edge() -> None:
    dem = _synthetic_64(3)
    edge = EdgeModel("margin", margin_m=50.0)
    for az, el in ((20.0, 3.0), (135.0, 5.0), (260.0, 4.0)):
        sun = _sun(az, el)
        fast = _fast(dem, sun, edge, Body.MOON)
        reference = brute_force_shadows(dem, sun, edge, Body.MOON)
        differ = fast != reference
        assert differ.mean() <= 0.005
        assert not (differ & ~_at_shadow_edge(reference)).any()


@pytest.mark.parametrize("elevation_deg", [10.0, 20.0, 45.0])
def test_step_casts_shadow_of_length_h_over_tan_elevation(elevation_deg: float) -> None:
    # Ground at 0 m west of column 40, a plateau 10 m high from column 40 on
    # (1 m cells); the Sun due east. The plateau's edge (cell 40's centre)
    # shadows cells within h / tan(e) of it; curvature over 60 m is 0.3 mm.
    h, cell, wall = 10.0, 1.0, 40
    z = np.zeros((30, 80))
    z[:, wall:] = h
    dem = _dem(z, cell)
    sun = _sun(90.0, elevation_deg)
    length_m = h / math.tan(math.radians(elevation_deg))
    distance = (wall - np.arange(wall)) * cell  # cell centre to the plateau edge
    expected = distance < length_m
    for shadow in (
        _fast(dem, sun, EdgeModel("flat"), Body.EARTH),
        brute_force_shadows(dem, sun, EdgeModel("flat"), Body.EARTH),
    ):
        west = shadow[:, :wall]
        # Every row: the shadow reaches h / tan(e), to within a cell.
        lengths = west[:, ::-1].sum(axis=1)
        assert np.all(np.abs(lengths - expected.sum()) <= 1)
        assert not shadow[:, wall:].any()  # the plateau top is lit


def test_flat_ground_is_never_shadowed_above_the_horizon() -> None:
    dem = _dem(np.full((40, 50), 123.0), 25.0)
    for az, el in ((10.0, 0.5), (100.0, 3.0), (222.0, 30.0), (300.0, 89.9)):
        assert not _fast(dem, _sun(az, el), EdgeModel("flat"), Body.EARTH).any()
        assert not brute_force_shadows(dem, _sun(az, el), EdgeModel("flat"), Body.EARTH).any()
    # At or below the horizon everything is shadowed.
    assert _fast(dem, _sun(10.0, -0.1), EdgeModel("flat"), Body.EARTH).all()
    assert brute_force_shadows(dem, _sun(10.0, -0.1), EdgeModel("flat"), Body.EARTH).all()


def _shadow_length_cells(shadow: NDArray[np.bool_]) -> int:
    """Shadowed cells west of the ridge (middle row), counted from the ridge."""
    row = shadow[shadow.shape[0] // 2, :-1][::-1]
    return int(np.argmin(row)) if not row.all() else row.size


@pytest.mark.parametrize(
    ("body", "cell_m", "height_m"), [(Body.EARTH, 100.0, 12.0), (Body.MOON, 25.0, 10.0)]
)
def test_curvature_lowers_a_far_ridge_as_predicted(
    body: Body, cell_m: float, height_m: float
) -> None:
    # Flat ground at 0 and a ridge `height_m` high along the east edge; the Sun
    # due east at 0.05 deg. A cell at distance d from the ridge is shadowed
    # while h - d^2 / (2 R) > d tan(e): up to d* = R (sqrt(t^2 + 2 h / R) - t).
    # Without the curvature term the shadow would reach h / t.
    cols = 241
    z = np.zeros((9, cols))
    z[:, -1] = height_m
    dem = _dem(z, cell_m, body)
    radius = BODY_CONSTANTS[body].mean_radius_m
    t = math.tan(math.radians(0.05))
    predicted_m = radius * (math.sqrt(t * t + 2.0 * height_m / radius) - t)
    flat_earth_m = height_m / t
    sun = _sun(90.0, 0.05)
    for shadow in (
        _fast(dem, sun, EdgeModel("flat"), body),
        brute_force_shadows(dem, sun, EdgeModel("flat"), body),
    ):
        length_m = _shadow_length_cells(shadow) * cell_m
        assert abs(length_m - predicted_m) <= cell_m  # to a cell
        # ... and the curvature term matters here: many cells shorter.
        assert flat_earth_m - length_m > 10 * cell_m


def test_flat_edge_model_above_the_dem_shadows_the_edge_cells() -> None:
    # Flat DEM at 0 m; beyond its edge flat ground at 50 m; the Sun low in the
    # east (5 deg) shadows the cells within 50 / tan 5 deg = 571 m of the east
    # edge (the edge is half a cell beyond the outer centres).
    cell = 10.0
    dem = _dem(np.zeros((20, 80)), cell)
    high = EdgeModel("flat", elevation_m=50.0)
    reach_m = 50.0 / math.tan(math.radians(5.0))
    to_edge_m = (dem.shape[1] - 1 - np.arange(dem.shape[1]) + 0.5) * cell
    expected = np.broadcast_to(to_edge_m < reach_m, dem.shape)
    for shadow in (
        _fast(dem, _sun(90.0, 5.0), high, Body.EARTH),
        brute_force_shadows(dem, _sun(90.0, 5.0), high, Body.EARTH),
    ):
        assert shadow[:, -1].all()
        assert (shadow != expected).sum() <= dem.shape[0]  # one column at most
    # The default edge (the DEM's minimum) and the margin model shadow nothing.
    assert not _fast(dem, _sun(90.0, 5.0), EdgeModel("flat"), Body.EARTH).any()
    assert not _fast(dem, _sun(90.0, 5.0), EdgeModel("margin", margin_m=30.0), Body.EARTH).any()


def test_margin_edge_model_flags_the_margin_cells() -> None:
    dem = _dem(np.zeros((30, 40)), 10.0)
    flags = unreliable_cells(dem, EdgeModel("margin", margin_m=50.0))
    # Centres 5, 15, ..., 45 m from the edge: 5 cells on each side.
    assert flags[:, :5].all() and flags[:, -5:].all() and flags[:5].all() and flags[-5:].all()
    assert not flags[5:-5, 5:-5].any()
    assert not unreliable_cells(dem, EdgeModel("flat")).any()


def test_nodata_cells_are_shadowed_and_not_occluders() -> None:
    z = np.zeros((30, 30))
    z[10:20, 20] = 100.0  # a tall wall ...
    nodata = np.zeros(z.shape, dtype=bool)
    nodata[10:20, 19:22] = True  # ... that is nodata
    nodata[5, 5] = True
    dem = Dem(z, 10.0, (0.0, 0.0), local_crs(Body.EARTH, LAT, LON).to_wkt(), nodata)
    for shadow in (
        _fast(dem, _sun(90.0, 5.0), EdgeModel("flat"), Body.EARTH),
        brute_force_shadows(dem, _sun(90.0, 5.0), EdgeModel("flat"), Body.EARTH),
    ):
        assert shadow[nodata].all()
        assert not shadow[~nodata].any()


def test_edge_model_rejects_bad_values() -> None:
    with pytest.raises(LightingError, match="kind"):
        EdgeModel("wall")
    with pytest.raises(LightingError, match="margin_m"):
        EdgeModel("margin", margin_m=-1.0)
    with pytest.raises(LightingError, match="elevation_m"):
        EdgeModel("flat", elevation_m=float("nan"))


def test_tiled_sweep_matches_brute_force_with_per_cell_directions() -> None:
    # 2 x 3 tiles of uneven size with very different Suns (real tiles differ by
    # 0.05 deg; these exaggerate it so that a tile taking another's cells or
    # occluders would show): each tile's cells against the reference marched
    # with that tile's direction, occluders from the whole DEM.
    dem = _synthetic_64(4)
    rows, cols = dem.shape
    south = [[0, 30, 0, 20], [0, 30, 20, 41], [0, 30, 41, cols]]
    north = [[30, rows, 0, 20], [30, rows, 20, 41], [30, rows, 41, cols]]
    bounds = np.array([*south, *north])
    suns = np.array(
        [_sun(az, el) for az, el in ((30, 4), (120, 6), (210, 3), (300, 5), (80, 8), (170, 4))]
    )
    per_cell = np.empty((rows, cols, 3))
    for (i0, i1, j0, j1), sun in zip(bounds, suns, strict=True):
        per_cell[i0:i1, j0:j1] = sun
    edge = EdgeModel("flat")
    fast = sweep_shadows(dem, suns[None], bounds, edge, Body.EARTH)[0]
    reference = brute_force_shadows(dem, per_cell, edge, Body.EARTH)
    differ = fast != reference
    assert differ.mean() <= 0.005
    # Tile seams are shadow edges of their own; a differing cell must sit at
    # a shadow edge of the reference within its tile.
    for i0, i1, j0, j1 in bounds:
        window = (slice(i0, i1), slice(j0, j1))
        assert not (differ[window] & ~_at_shadow_edge(reference[window])).any()
    assert reference.mean() > 0.05
