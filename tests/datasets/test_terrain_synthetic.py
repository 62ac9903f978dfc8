"""Synthetic polar terrain: determinism, drivability, gullies, promontory,
boulders."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pyproj
import pytest
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import ScenarioError
from sunsync.datasets.terrain import SyntheticTerrainSpec, horn_slope_rad, synthetic_polar_terrain

HAUGHTON = (75.38, -89.68)
STEEP_RAD = np.deg2rad(15.0)  # the rover's slope limit used by the brief
# 5 m cells resolve a 40 m wide gully (8 cells); 2 km keeps the test fast.
FINE = SyntheticTerrainSpec(size_m=2000.0, cell_size_m=5.0)


def _make(spec: SyntheticTerrainSpec, seed: int, body: Body = Body.EARTH):  # type: ignore[no-untyped-def]
    return synthetic_polar_terrain(spec, np.random.default_rng(seed), body, *HAUGHTON)


def test_same_seed_same_terrain_bit_for_bit() -> None:
    a, b = _make(SyntheticTerrainSpec(), 42), _make(SyntheticTerrainSpec(), 42)
    np.testing.assert_array_equal(a.dem.elevation_m, b.dem.elevation_m)
    np.testing.assert_array_equal(a.boulders_xyd_m, b.boulders_xyd_m)
    assert a.dem.elevation_m.tobytes() == b.dem.elevation_m.tobytes()
    c = _make(SyntheticTerrainSpec(), 43)
    assert np.abs(c.dem.elevation_m - a.dem.elevation_m).max() > 1.0  # a seed matters


def test_default_spec_grid_centred() -> None:
    terrain = _make(SyntheticTerrainSpec(), 1)
    dem = terrain.dem
    assert dem.shape == (201, 201)  # odd, so the map origin is the middle cell's centre
    assert dem.cell_size_m == 25.0
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    assert (xmin, xmax, ymin, ymax) == (-2512.5, 2512.5, -2512.5, 2512.5)
    assert dem.cell_of(0.0, 0.0) == (100, 100)
    assert not dem.nodata.any()
    crs = pyproj.CRS(dem.crs_wkt)
    x, y = pyproj.Transformer.from_crs(crs.geodetic_crs, crs, always_xy=True).transform(
        HAUGHTON[1], HAUGHTON[0]
    )
    assert abs(x) < 1e-6 and abs(y) < 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("spec", [SyntheticTerrainSpec(), FINE], ids=["25m", "5m"])
def test_mostly_drivable(spec: SyntheticTerrainSpec, seed: int) -> None:
    slope = horn_slope_rad(_make(spec, seed).dem.elevation_m, spec.cell_size_m)
    valid = np.isfinite(slope)
    assert np.mean(slope[valid] < STEEP_RAD) > 0.85  # the brief's drivability bound
    # And "gently sloping": the median cell is under 5 degrees.
    assert np.median(slope[valid]) < np.deg2rad(5.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gullies_have_steep_walls(seed: int) -> None:
    with_gullies = _make(FINE, seed)
    without = _make(replace(FINE, n_gullies=0), seed)  # each layer has its own rng stream
    carved_m = with_gullies.dem.elevation_m - without.dem.elevation_m
    gully = carved_m < -0.5  # the gully cells (the other layers are identical)
    assert 0.0 < gully.mean() < 0.1  # present, at low density
    assert carved_m.min() == pytest.approx(-FINE.gully_depth_m, abs=0.05)  # full depth on the floor
    steep = horn_slope_rad(with_gullies.dem.elevation_m, FINE.cell_size_m) > STEEP_RAD
    steep_before = horn_slope_rad(without.dem.elevation_m, FINE.cell_size_m) > STEEP_RAD
    assert steep[gully].sum() > 100  # the walls are impassable ...
    assert steep.sum() > steep_before.sum() + 100  # ... and it is the gullies that made them
    # They keep clear of the map origin, where missions start.
    xx, yy = with_gullies.dem.cell_centres_xy_m()
    assert not gully[np.hypot(xx, yy) < 0.1 * FINE.size_m].any()


def test_promontory_is_raised_and_rough() -> None:
    spec = SyntheticTerrainSpec()
    terrain = _make(spec, 5)
    flat = _make(replace(spec, promontory_height_m=0.0), 5)
    raised_m = terrain.dem.elevation_m - flat.dem.elevation_m
    px, py = spec.promontory_xy_m
    top_i, top_j = terrain.dem.cell_of(px, py)
    # 35 m +/- the roughness (12 % standard deviation, so within 3 sigma).
    assert raised_m[top_i, top_j] == pytest.approx(spec.promontory_height_m, rel=0.36)
    xx, yy = terrain.dem.cell_centres_xy_m()
    outside = np.hypot(xx - px, yy - py) > spec.promontory_radius_m
    assert np.all(raised_m[outside] == 0.0)
    slope = horn_slope_rad(terrain.dem.elevation_m, spec.cell_size_m)
    on_top = np.hypot(xx - px, yy - py) < 0.5 * spec.promontory_radius_m
    assert np.nanmean(slope[on_top]) > 1.5 * np.nanmean(slope[outside])  # rougher


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_boulders_poisson_density_and_sizes(seed: int) -> None:
    spec = SyntheticTerrainSpec()
    terrain = _make(spec, seed)
    boulders = terrain.boulders_xyd_m
    assert boulders.ndim == 2 and boulders.shape[1] == 3
    xmin, xmax, ymin, ymax = terrain.dem.extent_xy_m
    area_km2 = (xmax - xmin) * (ymax - ymin) / 1e6
    expected = spec.boulder_density_per_km2 * area_km2  # about 5050
    # Poisson: standard deviation sqrt(N); 4 sigma fails once in 16 000 seeds.
    assert abs(len(boulders) - expected) < 4.0 * np.sqrt(expected)
    assert np.all((boulders[:, 0] >= xmin) & (boulders[:, 0] < xmax))
    assert np.all((boulders[:, 1] >= ymin) & (boulders[:, 1] < ymax))
    d_min, d_max = spec.boulder_diameter_range_m
    assert np.all((boulders[:, 2] >= d_min) & (boulders[:, 2] <= d_max))
    assert np.median(boulders[:, 2]) < 0.5 * (d_min + d_max)  # many small, few large
    # Uniform in space: each quadrant holds a quarter, within 4 sigma.
    east, north = boulders[:, 0] > 0.0, boulders[:, 1] > 0.0
    for quadrant in (east & north, east & ~north, ~east & north, ~east & ~north):
        assert abs(quadrant.sum() - len(boulders) / 4) < 4.0 * np.sqrt(len(boulders) / 4)


def test_moon_and_no_boulders() -> None:
    spec = replace(SyntheticTerrainSpec(size_m=1000.0), boulder_density_per_km2=0.0)
    terrain = _make(spec, 0, Body.MOON)
    assert terrain.boulders_xyd_m.shape == (0, 3)
    assert pyproj.CRS(terrain.dem.crs_wkt).ellipsoid.semi_major_metre == 1_737_400.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("cell_size_m", 0.0),
        ("size_m", -1.0),
        ("n_gullies", -1),
        ("regional_slope_deg", 60.0),
        ("boulder_diameter_range_m", (2.0, 1.0)),
    ],
)
def test_bad_spec_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ScenarioError, match=field):
        replace(SyntheticTerrainSpec(), **{field: value})
