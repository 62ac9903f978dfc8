"""Lighting maps end to end: the tiling rule and tile directions, incidence,
the disk cache and the GeoTIFF stack export."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import rasterio
from numpy.typing import NDArray
from sunsync.datasets.bodies import BODY_CONSTANTS, Body
from sunsync.datasets.lighting import (
    EdgeModel,
    LightingError,
    LightingMaps,
    compute_lighting,
    export_geotiff_stack,
    load_or_compute_lighting,
    sun_tiles,
    tile_counts,
)
from sunsync.datasets.lighting import compute as lighting_compute
from sunsync.datasets.sunlight import Ephemeris, Site
from sunsync.datasets.terrain import Dem, SyntheticTerrainSpec, local_crs, synthetic_polar_terrain

HAUGHTON = Site(Body.EARTH, 75.38, -89.68, 200.0)
SHACKLETON = Site(Body.MOON, -89.9, 0.0, 0.0)
T0_NS = 995_500_800 * 1_000_000_000  # 2001-07-19T00:00Z
HOUR_NS = 3_600 * 1_000_000_000


@pytest.fixture(scope="module")
def ephemeris() -> Ephemeris:
    return Ephemeris()


def _flat_dem(site: Site, size_m: float, cell_m: float, z_m: float = 0.0) -> Dem:
    n = 2 * round(size_m / (2.0 * cell_m)) + 1
    return Dem(
        elevation_m=np.full((n, n), z_m),
        cell_size_m=cell_m,
        origin_xy_m=(-(n // 2) * cell_m, -(n // 2) * cell_m),
        crs_wkt=local_crs(site.body, site.latitude_deg, site.longitude_deg).to_wkt(),
        nodata=np.zeros((n, n), dtype=bool),
    )


def _small_dem(seed: int = 7) -> Dem:
    spec = SyntheticTerrainSpec(
        size_m=400.0,
        cell_size_m=10.0,
        relief_m=8.0,
        promontory_xy_m=(-100.0, 100.0),
        promontory_radius_m=100.0,
        promontory_height_m=20.0,
        gully_width_m=60.0,
    )
    return synthetic_polar_terrain(
        spec, np.random.default_rng(seed), Body.EARTH, HAUGHTON.latitude_deg, HAUGHTON.longitude_deg
    ).dem


def test_tiling_rule_one_direction_for_5_km_on_earth_tiles_for_30_km_and_the_moon() -> None:
    # devon-2001's 5 km (201 cells of 25 m: 5025 m, 0.0452 deg) stays one tile.
    assert tile_counts(_flat_dem(HAUGHTON, 5000.0, 25.0), Body.EARTH) == (1, 1)
    # 30 km on Earth (61 cells of 500 m: 30.5 km, 0.274 deg): 6 x 6 tiles.
    assert tile_counts(_flat_dem(HAUGHTON, 30000.0, 500.0), Body.EARTH) == (6, 6)
    # 5 km on the Moon (0.165 deg): 4 x 4.
    assert tile_counts(_flat_dem(SHACKLETON, 5000.0, 25.0), Body.MOON) == (4, 4)


def test_one_tile_direction_is_the_sun_in_map(ephemeris: Ephemeris) -> None:
    t = T0_NS + np.arange(4) * 6 * HOUR_NS
    tiles = sun_tiles(_flat_dem(HAUGHTON, 5000.0, 25.0), HAUGHTON, t, ephemeris)
    assert tiles.n_tiles == 1
    # The DEM is centred on the site: its frame is the site's ENU (1e-12: round-off).
    np.testing.assert_allclose(tiles.directions[:, 0], tiles.sun_enu, atol=1e-12)


@pytest.mark.parametrize("site", [HAUGHTON, SHACKLETON], ids=["earth", "moon"])
def test_tile_directions_differ_by_the_tiles_angular_offset(
    site: Site, ephemeris: Ephemeris
) -> None:
    size_m = 30000.0 if site.body is Body.EARTH else 6000.0
    dem = _flat_dem(site, size_m, 500.0 if site.body is Body.EARTH else 50.0)
    t = T0_NS + np.arange(3) * 8 * HOUR_NS
    tiles = sun_tiles(dem, site, t, ephemeris)
    assert tiles.n_tiles > 1
    radius = BODY_CONSTANTS[site.body].mean_radius_m
    s = tiles.sun_enu  # (T, 3)
    for tile in range(tiles.n_tiles):
        x, y = tiles.centres_xy_m[tile]
        # Small-angle offset of a tile at (x, y): s' = s + theta x s with
        # theta = (y, -x, 0) / R; the Sun stands higher by (x s_x + y s_y) / R.
        theta = np.array([y, -x, 0.0]) / radius
        predicted = s + np.cross(theta, s)
        offset = np.linalg.norm(predicted - s, axis=-1)
        error = np.linalg.norm(tiles.directions[:, tile] - predicted, axis=-1)
        # 1.5 %: the WGS84 radii of curvature at 75 N differ from the mean
        # radius by up to 0.6 %, plus second-order terms; the Moon is a sphere.
        assert np.all(error <= 0.015 * offset + 1e-9)
    # Opposite corner tiles differ by about the DEM's angular size.
    corners = np.linalg.norm(tiles.centres_xy_m[-1] - tiles.centres_xy_m[0]) / radius
    angle = np.arccos(np.clip(np.sum(tiles.directions[:, 0] * tiles.directions[:, -1], -1), -1, 1))
    assert np.all(angle <= corners * 1.01) and np.all(angle >= 0.1 * corners)


def test_compute_lighting_on_flat_ground_gives_sin_elevation(ephemeris: Ephemeris) -> None:
    dem = _flat_dem(HAUGHTON, 500.0, 25.0, z_m=200.0)
    t = T0_NS + np.arange(6) * 4 * HOUR_NS
    maps = compute_lighting(dem, HAUGHTON, t, ephemeris)
    assert maps.shadowed.shape == (6, *dem.shape) and maps.shadowed.dtype == np.bool_
    assert maps.normal_enu.dtype == np.float32 and maps.unreliable.shape == dem.shape
    assert not maps.shadowed.any()  # polar day in July; flat ground
    for k in range(6):
        # Flat ground: cos incidence = sin(elevation); 1e-4: float32 normals
        # and each cell's 250 m / R tilt (4e-5 rad).
        np.testing.assert_allclose(maps.cos_incidence(k), maps.sun_enu[k, 2], atol=1e-4)


def test_compute_lighting_shadows_everything_at_night_and_rejects_bad_times(
    ephemeris: Ephemeris,
) -> None:
    dem = _small_dem()
    winter = 978_307_200 * 1_000_000_000  # 2001-01-01T00:00Z, polar night at 75 N
    maps = compute_lighting(dem, HAUGHTON, np.array([winter]), ephemeris)
    assert maps.sun_enu[0, 2] < 0.0 and maps.shadowed.all()
    assert np.all(maps.cos_incidence(0) == 0.0)
    with pytest.raises(LightingError, match="t_ns"):
        compute_lighting(dem, HAUGHTON, np.array([1.5e18]), ephemeris)


def test_normals_are_unit_and_tilted_like_the_terrain(ephemeris: Ephemeris) -> None:
    # A plane rising 10 % eastward: normal (-0.1, 0, 1) / |.| everywhere,
    # borders included (the edge is held for Horn's window).
    dem = _flat_dem(HAUGHTON, 300.0, 10.0)
    xx, _ = dem.cell_centres_xy_m()
    dem = Dem(0.1 * xx, dem.cell_size_m, dem.origin_xy_m, dem.crs_wkt, dem.nodata)
    maps = compute_lighting(dem, HAUGHTON, np.array([T0_NS]), ephemeris)
    expected = np.array([-0.1, 0.0, 1.0]) / math.sqrt(1.01)
    # 2e-4: float32, each cell's tilt (150 m / R = 2.4e-5 rad), and the held
    # edge, which halves Horn's slope on the border.
    interior = maps.normal_enu[1:-1, 1:-1]
    np.testing.assert_allclose(np.linalg.norm(maps.normal_enu, axis=-1), 1.0, atol=1e-6)
    np.testing.assert_allclose(interior, np.broadcast_to(expected, interior.shape), atol=2e-4)
    assert not maps.unreliable.any()


def _equal(a: LightingMaps, b: LightingMaps) -> bool:
    return (
        np.array_equal(a.t_ns, b.t_ns)
        and np.array_equal(a.sun_enu, b.sun_enu)
        and np.array_equal(a.shadowed, b.shadowed)
        and np.array_equal(a.normal_enu, b.normal_enu)
        and np.array_equal(a.unreliable, b.unreliable)
    )


def test_cache_loads_misses_and_recovers(
    tmp_path: Path, ephemeris: Ephemeris, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[int] = []
    real = lighting_compute.compute_lighting

    def counting(*args: object, **kwargs: object) -> LightingMaps:
        calls.append(1)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(lighting_compute, "compute_lighting", counting)
    dem = _small_dem()
    t = T0_NS + np.arange(5) * 3 * HOUR_NS
    first = load_or_compute_lighting(dem, HAUGHTON, t, ephemeris, tmp_path)
    assert len(calls) == 1
    files = list(tmp_path.glob("lighting-*.npz"))
    assert len(files) == 1 and not list(tmp_path.glob(".*.tmp"))  # atomic, no leftovers
    second = load_or_compute_lighting(dem, HAUGHTON, t, ephemeris, tmp_path)
    assert len(calls) == 1 and _equal(first, second)

    # A changed DEM, times, site or edge model misses.
    other_dem = Dem(
        dem.elevation_m + 0.01, dem.cell_size_m, dem.origin_xy_m, dem.crs_wkt, dem.nodata
    )
    load_or_compute_lighting(other_dem, HAUGHTON, t, ephemeris, tmp_path)
    assert len(calls) == 2
    load_or_compute_lighting(dem, HAUGHTON, t + 1, ephemeris, tmp_path)
    assert len(calls) == 3
    moved = Site(Body.EARTH, 75.39, -89.68, 200.0)
    load_or_compute_lighting(dem, moved, t, ephemeris, tmp_path)
    assert len(calls) == 4
    load_or_compute_lighting(
        dem, HAUGHTON, t, ephemeris, tmp_path, EdgeModel("margin", margin_m=20.0)
    )
    assert len(calls) == 5

    # A corrupt file is recomputed (and rewritten), not fatal.
    files[0].write_bytes(b"not a zip file")
    third = load_or_compute_lighting(dem, HAUGHTON, t, ephemeris, tmp_path)
    assert len(calls) == 6 and _equal(first, third)
    fourth = load_or_compute_lighting(dem, HAUGHTON, t, ephemeris, tmp_path)
    assert len(calls) == 6 and _equal(first, fourth)
    # ... and so is a truncated one.
    data = files[0].read_bytes()
    files[0].write_bytes(data[: len(data) // 2])
    load_or_compute_lighting(dem, HAUGHTON, t, ephemeris, tmp_path)
    assert len(calls) == 7


def _stripe_maps(dem: Dem) -> LightingMaps:
    """Hand-made maps: time k shadows rows >= k (rows below k, the south, lit)."""
    rows, cols = dem.shape
    shadowed = np.zeros((3, rows, cols), dtype=bool)
    for k in range(3):
        shadowed[k, k:, :] = True
    normal = np.zeros((rows, cols, 3), dtype=np.float32)
    normal[..., 2] = 1.0
    sun = np.array([[0.0, 0.6, 0.8], [0.0, 0.8, 0.6], [0.6, 0.0, 0.8]])
    t = T0_NS + np.arange(3, dtype=np.int64) * 300 * 1_000_000_000
    return LightingMaps(t_ns=t, sun_enu=sun, shadowed=shadowed, normal_enu=normal)


@pytest.mark.parametrize("what", ["shadow", "incidence"])
def test_geotiff_stack_bands_orientation_crs(tmp_path: Path, what: str) -> None:
    dem = _flat_dem(HAUGHTON, 90.0, 10.0)  # 9 x 9
    maps = _stripe_maps(dem)
    path = tmp_path / f"{what}.tif"
    export_geotiff_stack(maps, dem, path, what=what)
    with rasterio.open(path) as src:
        assert src.count == 3
        assert src.crs == rasterio.crs.CRS.from_wkt(dem.crs_wkt)
        xmin, _, _, ymax = dem.extent_xy_m
        assert src.transform.c == pytest.approx(xmin) and src.transform.f == pytest.approx(ymax)
        assert src.descriptions == (
            "2001-07-19T00:00:00Z",
            "2001-07-19T00:05:00Z",
            "2001-07-19T00:10:00Z",
        )
        bands = src.read()
    for k in range(3):
        # North row first in the file: the file flipped is the grid (row 0 south).
        expected = maps.shadowed[k] if what == "shadow" else maps.cos_incidence(k)
        np.testing.assert_array_equal(bands[k][::-1], expected.astype(bands.dtype))
    # Time 1 shadows all but row 0, the south row, which is the file's last.
    if what == "shadow":
        assert not bands[1][-1].any() and bands[1][0].all()
    else:
        np.testing.assert_allclose(bands[1][-1], 0.6, atol=1e-6)  # lit south row: sin e
        assert not list(tmp_path.glob(".*.tmp"))


def test_geotiff_stack_rejects_bad_requests(tmp_path: Path) -> None:
    dem = _flat_dem(HAUGHTON, 90.0, 10.0)
    maps = _stripe_maps(dem)
    with pytest.raises(LightingError, match="what"):
        export_geotiff_stack(maps, dem, tmp_path / "x.tif", what="albedo")
    with pytest.raises(LightingError, match="folder"):
        export_geotiff_stack(maps, dem, tmp_path / "missing" / "x.tif")
    bigger = _flat_dem(HAUGHTON, 110.0, 10.0)
    with pytest.raises(LightingError, match="shape"):
        export_geotiff_stack(maps, bigger, tmp_path / "x.tif")


def test_lighting_maps_without_flags_defaults_to_none_unreliable() -> None:
    dem = _flat_dem(HAUGHTON, 90.0, 10.0)
    maps = _stripe_maps(dem)
    flags: NDArray[np.bool_] = maps.unreliable
    assert flags.shape == dem.shape and not flags.any()
