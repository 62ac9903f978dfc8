"""GeoTIFF load and write, and matplotlib's Jacksboro DEM relocated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyproj
import pytest
import rasterio
from matplotlib import cbook
from rasterio.transform import Affine
from sunsync.datasets.bodies import Body
from sunsync.datasets.errors import DemError
from sunsync.datasets.terrain import (
    Dem,
    load_geotiff,
    load_jacksboro,
    local_crs,
    roughness_range_m,
    write_geotiff,
)

HAUGHTON = (75.38, -89.68)  # Haughton crater, Devon Island (approximate)


def _north_up(west: float, north: float, dx: float, dy: float) -> Affine:
    return Affine(dx, 0.0, west, 0.0, -dy, north)


def _write_raw(
    path: Path, band: np.ndarray, crs: str | None, transform: object, nodata: float | None
) -> None:
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=band.shape[0],
        width=band.shape[1],
        count=1,
        dtype=band.dtype,
        crs=crs,
        transform=transform,
        nodata=nodata,
    ) as dst:
        dst.write(band, 1)


def _analytic_dem(body: Body) -> Dem:
    rng = np.random.default_rng(3)
    cell = 10.0
    origin = (-200.0, -100.0)  # cell centres on multiples of the cell: the loaders' grid
    i, j = np.indices((21, 41))
    x, y = origin[0] + j * cell, origin[1] + i * cell
    z = 50.0 + 0.01 * x + 0.05 * y + rng.normal(0.0, 0.3, x.shape)
    z[3, 5] = np.nan
    return Dem(z, cell, origin, local_crs(body, *HAUGHTON).to_wkt(), np.isnan(z))


@pytest.mark.parametrize("body", list(Body))
def test_write_then_load_on_the_same_grid(tmp_path: Path, body: Body) -> None:
    dem = _analytic_dem(body)
    path = tmp_path / "dem.tif"
    write_geotiff(dem, path)
    with rasterio.open(path) as src:
        assert src.dtypes[0] == "float32"
        north_up = src.read(1)
        assert np.isnan(src.nodata)
    # The file is north-up: its first row is the Dem's last (northern) row.
    np.testing.assert_allclose(north_up[0], dem.elevation_m[-1], atol=1e-4)
    back = load_geotiff(path, body, *HAUGHTON, dem.cell_size_m)
    assert back.shape == dem.shape
    assert back.origin_xy_m == pytest.approx(dem.origin_xy_m, abs=1e-6)
    np.testing.assert_array_equal(back.nodata, dem.nodata)
    # 1e-3 m: float32 storage of ~50 m values is 4e-6 m; GDAL's bilinear at
    # the exact cell centres adds only round-off.
    valid = ~dem.nodata
    np.testing.assert_allclose(back.elevation_m[valid], dem.elevation_m[valid], atol=1e-3)
    assert pyproj.CRS(back.crs_wkt).equals(pyproj.CRS(dem.crs_wkt), ignore_axis_order=True)
    # Atomic write: no temporary file is left next to it, and a rewrite replaces it.
    write_geotiff(dem, path)
    assert [p.name for p in tmp_path.iterdir()] == ["dem.tif"]


def test_write_into_a_missing_folder_names_the_file(tmp_path: Path) -> None:
    target = tmp_path / "nope" / "dem.tif"
    with pytest.raises(DemError, match=r"dem\.tif"):
        write_geotiff(_analytic_dem(Body.EARTH), target)


def test_load_epsg4326_geotiff_reprojected_and_centred(tmp_path: Path) -> None:
    lat0, lon0 = HAUGHTON
    d_deg = 0.001
    rows, cols = 20, 40  # 0.02 deg of latitude (2.2 km) by 0.04 of longitude (1.1 km)
    north, west = lat0 + 0.5 * rows * d_deg, lon0 - 0.5 * cols * d_deg
    lat_c = north - (np.arange(rows) + 0.5) * d_deg  # row 0 north
    lon_c = west + (np.arange(cols) + 0.5) * d_deg
    # Elevation linear in latitude and longitude: bilinear reproduces it exactly.
    elevation = 100.0 + 2000.0 * (lat_c[:, None] - lat0) + 500.0 * (lon_c[None, :] - lon0)
    path = tmp_path / "geographic.tif"
    _write_raw(
        path, elevation.astype(np.float32), "EPSG:4326", _north_up(west, north, d_deg, d_deg), None
    )
    cell = 20.0
    dem = load_geotiff(path, Body.EARTH, lat0, lon0, cell)
    # Footprint: 2.2 km north-south by 1.1 km east-west, centred on the origin.
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    assert 2200.0 < ymax - ymin < 2300.0
    assert 1100.0 < xmax - xmin < 1200.0
    xx, yy = dem.cell_centres_xy_m()
    valid = ~dem.nodata
    assert valid.mean() > 0.9  # only slivers at the edges of the footprint are empty
    assert abs(xx[valid].mean()) < cell and abs(yy[valid].mean()) < cell
    assert dem.elevation_at(0.0, 0.0) == pytest.approx(100.0, abs=1e-3)
    # Every cell against the function at its own lon/lat, away from the edges
    # (where GDAL's bilinear has fewer than four source pixels).
    crs = pyproj.CRS(dem.crs_wkt)
    to_geo = pyproj.Transformer.from_crs(crs, crs.geodetic_crs, always_xy=True)
    lon, lat = to_geo.transform(xx, yy)
    inner = (
        valid
        & (np.abs(lat - lat0) < 0.5 * rows * d_deg - d_deg)
        & (np.abs(lon - lon0) < 0.5 * cols * d_deg - d_deg)
    )
    assert inner.sum() > 2000
    expected = 100.0 + 2000.0 * (lat - lat0) + 500.0 * (lon - lon0)
    # 1e-3 m: float32 storage of ~100 m (1e-5 m) plus reprojection round-off.
    np.testing.assert_allclose(dem.elevation_m[inner], expected[inner], atol=1e-3)
    # Rising north in the file, so rising with the row index here.
    assert dem.elevation_at(0.0, 800.0) > dem.elevation_at(0.0, -800.0) + 25.0


def test_load_real_utm_geotiff_against_an_independent_interpolator(shared_data) -> None:  # type: ignore[no-untyped-def]
    """The Longyearbyen crop (EPSG:25833, 20 m, -9999 nodata) onto a 15 m local
    grid, checked cell by cell against scipy's linear RegularGridInterpolator
    on the UTM pixel centres."""
    from scipy.interpolate import RegularGridInterpolator

    path = shared_data(
        "dem", "xdem_longyearbyen", "test_data", "gdal", "shifted_reprojected_xoff20.0_yoff20.0.tif"
    )
    with rasterio.open(path) as src:
        z = src.read(1).astype(np.float64)
        z[z == src.nodata] = np.nan
        t = src.transform
        utm = pyproj.CRS.from_wkt(src.crs.to_wkt())
    rows, cols = z.shape
    east_c = t.c + (np.arange(cols) + 0.5) * t.a
    north_c = t.f + (np.arange(rows) + 0.5) * t.e  # decreasing
    centre_e, centre_n = t.c + 0.5 * cols * t.a, t.f + 0.5 * rows * t.e
    lon0, lat0 = pyproj.Transformer.from_crs(utm, utm.geodetic_crs, always_xy=True).transform(
        centre_e, centre_n
    )
    dem = load_geotiff(path, Body.EARTH, lat0, lon0, 15.0)
    assert abs(dem.extent_xy_m[0] + dem.extent_xy_m[1]) < 2 * 15.0  # centred
    xx, yy = dem.cell_centres_xy_m()
    to_utm = pyproj.Transformer.from_crs(pyproj.CRS(dem.crs_wkt), utm, always_xy=True)
    e, n = to_utm.transform(xx, yy)
    reference = RegularGridInterpolator(
        (north_c[::-1], east_c), z[::-1], method="linear", bounds_error=False
    )((n, e))
    both = np.isfinite(reference) & ~dem.nodata
    assert both.sum() > 0.8 * np.isfinite(reference).sum() > 3000
    # 1e-6 m: the same bilinear weights, float64 round-off on ~600 m heights.
    np.testing.assert_allclose(dem.elevation_m[both], reference[both], rtol=0, atol=1e-6)
    assert np.nanmin(dem.elevation_m) >= np.nanmin(z) and np.nanmax(dem.elevation_m) <= np.nanmax(z)


def test_geotiff_without_crs_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "no_crs.tif"
    _write_raw(path, np.ones((4, 4), np.float32), None, _north_up(0, 40, 10, 10), None)
    with pytest.raises(DemError, match=r"GeoTIFF has no CRS; .*no_crs\.tif"):
        load_geotiff(path, Body.EARTH, *HAUGHTON, 10.0)


def test_all_nodata_geotiff_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.tif"
    band = np.full((4, 4), -9999.0, np.float32)
    _write_raw(path, band, "EPSG:4326", _north_up(-89.7, 75.4, 0.001, 0.001), -9999.0)
    with pytest.raises(DemError, match=r"empty\.tif.*all nodata"):
        load_geotiff(path, Body.EARTH, *HAUGHTON, 10.0)


def test_unreadable_and_wrong_body_geotiff(tmp_path: Path) -> None:
    junk = tmp_path / "junk.tif"
    junk.write_text("not a tiff")
    with pytest.raises(DemError, match=r"junk\.tif"):
        load_geotiff(junk, Body.EARTH, *HAUGHTON, 10.0)
    with pytest.raises(DemError, match=r"missing\.tif"):
        load_geotiff(tmp_path / "missing.tif", Body.EARTH, *HAUGHTON, 10.0)
    earth = tmp_path / "earth.tif"
    _write_raw(
        earth, np.ones((4, 4), np.float32), "EPSG:4326", _north_up(-89.7, 75.4, 1e-3, 1e-3), None
    )
    with pytest.raises(DemError, match=r"earth\.tif.*MOON"):
        load_geotiff(earth, Body.MOON, *HAUGHTON, 10.0)


def test_jacksboro_resampled_and_relocated() -> None:
    source = cbook.get_sample_data("jacksboro_fault_dem.npz")
    z_src = source["elevation"].astype(np.float64)
    lat0, lon0 = HAUGHTON
    cell = 90.0
    dem = load_jacksboro(Body.EARTH, lat0, lon0, cell)
    xmin, xmax, ymin, ymax = dem.extent_xy_m
    # True size: 344 rows of 1/1200 deg of latitude (92.5 m at 36.6 N) and 403
    # columns of 1/1200 deg of longitude (74.6 m). The footprint's bounding box
    # grows by up to one cell each side (edge cells, meridian convergence).
    geod = pyproj.Geod(ellps="WGS84")
    north_south_m = geod.inv(-84.25, float(source["ymin"]), -84.25, float(source["ymax"]))[2]
    east_west_m = geod.inv(float(source["xmin"]), 36.59, float(source["xmax"]), 36.59)[2]
    assert 344 * 92.0 < north_south_m < 344 * 93.0
    assert 403 * 74.0 < east_west_m < 403 * 75.0
    assert north_south_m <= ymax - ymin <= north_south_m + 2 * cell
    assert east_west_m <= xmax - xmin <= east_west_m + 2 * cell
    # Centred on the map origin (within a cell).
    assert abs(xmin + xmax) <= cell and abs(ymin + ymax) <= cell
    # Elevations: bilinear stays inside the source's range, and with cells no
    # wider than two source cells some sample has the extreme cell as a corner,
    # so it is within the extreme cell's 3 x 3 range of it.
    rough = roughness_range_m(z_src)
    low_tol = np.nanmin(np.where(z_src == z_src.min(), rough, np.nan))
    high_tol = np.nanmin(np.where(z_src == z_src.max(), rough, np.nan))
    lo, hi = np.nanmin(dem.elevation_m), np.nanmax(dem.elevation_m)
    assert z_src.min() <= lo <= z_src.min() + low_tol
    assert z_src.max() - high_tol <= hi <= z_src.max()
    # Relocated: the CRS is the local AEQD at the given origin, not Tennessee.
    crs = pyproj.CRS(dem.crs_wkt)
    assert crs.equals(local_crs(Body.EARTH, lat0, lon0))
    x, y = pyproj.Transformer.from_crs(crs.geodetic_crs, crs, always_xy=True).transform(lon0, lat0)
    assert abs(x) < 1e-6 and abs(y) < 1e-6

    # Orientation: the source's row 0 is north (its `ymin` key is the north
    # edge; matplotlib draws it with origin="upper"), ours is south. The
    # quadrant means agree (10 m: resampling and the nodata corners).
    def quadrants(z: np.ndarray, north_first: bool) -> np.ndarray:
        r, c = z.shape
        north, south = (z[: r // 2], z[r // 2 :]) if north_first else (z[r // 2 :], z[: r // 2])
        halves = [north[:, : c // 2], north[:, c // 2 :], south[:, : c // 2], south[:, c // 2 :]]
        return np.array([np.nanmean(q) for q in halves])  # NW, NE, SW, SE

    src_q, dem_q = quadrants(z_src, True), quadrants(dem.elevation_m, False)
    np.testing.assert_allclose(dem_q, src_q, atol=10.0)
    assert np.ptp(src_q) > 100.0  # the quadrants differ enough for this to mean something


def test_jacksboro_on_the_moon_keeps_the_shape() -> None:
    earth = load_jacksboro(Body.EARTH, -89.5, 0.0, 200.0)
    moon = load_jacksboro(Body.MOON, -89.5, 0.0, 200.0)
    np.testing.assert_array_equal(earth.elevation_m, moon.elevation_m)
    assert pyproj.CRS(moon.crs_wkt).ellipsoid.semi_major_metre == 1_737_400.0
