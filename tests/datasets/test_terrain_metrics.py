"""DEM metrics against GDAL's outputs on a real DEM, and against slow obvious
per-cell references."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rasterio
from sunsync.datasets.terrain import hillshade, horn_gradient, horn_slope_rad, roughness_range_m

LONGYEARBYEN = ("dem", "xdem_longyearbyen")
CELL_M = 20.0  # the crop's native grid (EPSG:25833, 20 m), see its NOTE.md


def _gdal(shared_data, name: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    """A GDAL output as float64, north-up like the .npy, nodata -> NaN."""
    with rasterio.open(shared_data(*LONGYEARBYEN, "test_data", "gdal", name)) as src:
        band = src.read(1).astype(np.float64)
        band[band == src.nodata] = np.nan
    return band


@pytest.fixture
def crop(shared_data) -> np.ndarray:  # type: ignore[no-untyped-def]
    # North-up (row 0 north), like the .tif files: the GDAL outputs share its
    # transform, and shifted_reprojected_xoff20_yoff20.tif is it moved one cell.
    return np.load(shared_data(*LONGYEARBYEN, "dem_crop_reconstructed_from_shift20.npy")).astype(
        np.float64
    )


def test_horn_slope_matches_gdal_slope_horn(shared_data, crop) -> None:  # type: ignore[no-untyped-def]
    gdal_deg = _gdal(shared_data, "slope_Horn.tif")
    # Slope does not depend on row order; compute in our convention (row 0 south).
    ours_deg = np.rad2deg(horn_slope_rad(crop[::-1], CELL_M))[::-1]
    both = np.isfinite(ours_deg) & np.isfinite(gdal_deg)
    # GDAL had the original crop's edge values, so it is valid on the whole
    # interior; our crop lost a column and a row (NaN), which costs one more.
    assert both.sum() == 2397
    # 0.01 degree: GDAL computes in float32 (1e-4 degree here, see NOTE.md).
    np.testing.assert_allclose(ours_deg[both], gdal_deg[both], rtol=0.0, atol=0.01)
    # GDAL's border (no -compute_edges) is NaN in ours too.
    assert np.all(np.isnan(ours_deg[np.isnan(gdal_deg)]))


def test_roughness_matches_gdal_exactly(shared_data, crop) -> None:  # type: ignore[no-untyped-def]
    gdal_m = _gdal(shared_data, "roughness.tif")
    ours_m = roughness_range_m(crop)
    both = np.isfinite(ours_m) & np.isfinite(gdal_m)
    assert both.sum() == 2397
    # Exact: max - min of float32 values within a factor of two of each other
    # is exact in float32 (Sterbenz), so GDAL and float64 agree to the bit.
    np.testing.assert_array_equal(ours_m[both], gdal_m[both])
    assert np.all(np.isnan(ours_m[np.isnan(gdal_m)]))
    # Orientation-independent.
    np.testing.assert_array_equal(roughness_range_m(crop[::-1])[::-1], ours_m)


def test_hillshade_matches_gdal(shared_data, crop) -> None:  # type: ignore[no-untyped-def]
    gdal_byte = _gdal(shared_data, "hillshade_Horn.tif")  # default az 315, alt 45; 0 = nodata
    gdal_byte[gdal_byte == 0.0] = np.nan
    ours = hillshade(crop, CELL_M, row0_is_south=False)
    both = np.isfinite(ours) & np.isfinite(gdal_byte)
    assert both.sum() == 2397
    # GDAL rounds its float shade to a byte, so we agree to half a grey level
    # (plus 1e-3 for its approximate inverse square root).
    assert np.max(np.abs(ours[both] - gdal_byte[both])) <= 0.5 + 1e-3
    assert np.mean(np.round(ours[both]) == gdal_byte[both]) > 0.99
    # The same result in our row order.
    np.testing.assert_allclose(hillshade(crop[::-1], CELL_M)[::-1], ours, rtol=0, atol=1e-12)
    assert np.nanmin(ours) >= 1.0
    assert np.nanmax(ours) <= 255.0


def test_hillshade_lights_the_slope_facing_the_sun() -> None:
    rows, cols, cell = 7, 7, 10.0
    y = np.arange(rows)[:, None] * cell * np.ones((1, cols))
    rising_north = 0.5 * y  # faces south
    from_south = hillshade(rising_north, cell, azimuth_deg=180.0, altitude_deg=30.0)
    from_north = hillshade(rising_north, cell, azimuth_deg=0.0, altitude_deg=30.0)
    assert np.nanmin(from_south) > np.nanmax(from_north)
    # A flat plane under the Sun at altitude H: 1 + 254 sin H.
    flat = hillshade(np.zeros((5, 5)), cell, altitude_deg=30.0)
    np.testing.assert_allclose(flat[1:-1, 1:-1], 1.0 + 254.0 * 0.5, atol=1e-9)


def _slow_horn(z: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Horn (1981) cell by cell, rows increasing north: the obvious way."""
    rows, cols = z.shape
    gx = np.full(z.shape, np.nan)
    gy = np.full(z.shape, np.nan)
    for i in range(1, rows - 1):
        for j in range(1, cols - 1):
            w = z[i - 1 : i + 2, j - 1 : j + 2]  # w[0] is the southern row
            if np.isnan(w).any():
                continue
            gx[i, j] = ((w[0, 2] + 2 * w[1, 2] + w[2, 2]) - (w[0, 0] + 2 * w[1, 0] + w[2, 0])) / (
                8 * cell
            )
            gy[i, j] = ((w[2, 0] + 2 * w[2, 1] + w[2, 2]) - (w[0, 0] + 2 * w[0, 1] + w[0, 2])) / (
                8 * cell
            )
    return gx, gy


def _slow_range(z: np.ndarray) -> np.ndarray:
    rows, cols = z.shape
    out = np.full(z.shape, np.nan)
    for i in range(1, rows - 1):
        for j in range(1, cols - 1):
            w = z[i - 1 : i + 2, j - 1 : j + 2]
            if not np.isnan(w).any():
                out[i, j] = w.max() - w.min()
    return out


def test_vectorised_metrics_equal_slow_references() -> None:
    rng = np.random.default_rng(20240611)
    z = rng.normal(100.0, 5.0, size=(13, 17))
    z[rng.integers(0, 13, 4), rng.integers(0, 17, 4)] = np.nan
    cell = 3.0
    gx, gy = horn_gradient(z, cell)
    sx, sy = _slow_horn(z, cell)
    # 1e-12: the same sums in a different order (values ~100, gradients ~1).
    np.testing.assert_allclose(gx, sx, rtol=0, atol=1e-12)
    np.testing.assert_allclose(gy, sy, rtol=0, atol=1e-12)
    slope = horn_slope_rad(z, cell)
    slow_slope = np.array(
        [math.atan(math.hypot(a, b)) for a, b in zip(sx.ravel(), sy.ravel(), strict=True)]
    )
    np.testing.assert_allclose(slope, slow_slope.reshape(z.shape), rtol=0, atol=1e-12)
    np.testing.assert_allclose(roughness_range_m(z), _slow_range(z), rtol=0, atol=1e-12)
    assert np.isnan(slope[0]).all() and np.isnan(slope[:, -1]).all()
    assert np.isfinite(slope).sum() > 50  # the comparison covered real cells


def test_gradient_orientation_and_value_on_a_plane() -> None:
    cell = 5.0
    i, j = np.mgrid[0:6, 0:8]
    z = 0.1 * (j * cell) + 0.3 * (i * cell) + 7.0  # rises east (0.1) and north (0.3)
    gx, gy = horn_gradient(z, cell)
    np.testing.assert_allclose(gx[1:-1, 1:-1], 0.1, atol=1e-12)
    np.testing.assert_allclose(gy[1:-1, 1:-1], 0.3, atol=1e-12)
    np.testing.assert_allclose(
        horn_slope_rad(z, cell)[1:-1, 1:-1], math.atan(math.hypot(0.1, 0.3)), atol=1e-12
    )


def test_tiny_and_bad_inputs() -> None:
    assert np.isnan(horn_slope_rad(np.zeros((2, 5)), 1.0)).all()
    assert np.isnan(roughness_range_m(np.zeros((5, 2)))).all()
    with pytest.raises(ValueError, match="cell_size_m"):
        horn_gradient(np.zeros((4, 4)), 0.0)
    with pytest.raises(ValueError, match="2-D"):
        roughness_range_m(np.zeros(9))
