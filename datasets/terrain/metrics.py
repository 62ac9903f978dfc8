"""DEM metrics on a plain elevation array and a cell size, vectorised numpy.

All functions take an array in the `Dem` grid convention (row index increasing
north, column index increasing east) unless told otherwise, and return an
array of the same shape that is NaN on the one-cell border (GDAL's behaviour
without `-compute_edges`) and wherever the 3 x 3 window touches a NaN.

References: Horn, B. K. P. (1981), "Hill shading and the reflectance map",
Proc. IEEE 69(1), 14-47 (the 3 x 3 gradient); GDAL `gdaldem` documentation
and `apps/gdaldem_lib.cpp` (roughness as max minus min of the window; the
hillshade formula and its 1..255 byte scale).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _as_grid(elevation_m: ArrayLike) -> NDArray[np.float64]:
    z = np.asarray(elevation_m, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"elevation_m must be a 2-D array (rows, cols); got shape {z.shape}")
    return z


def _check_cell(cell_size_m: float) -> float:
    cell = float(cell_size_m)
    if not (np.isfinite(cell) and cell > 0.0):
        raise ValueError(f"cell_size_m={cell_size_m!r} must be a positive finite number")
    return cell


def _window(z: NDArray[np.float64], di: int, dj: int) -> NDArray[np.float64]:
    """The interior (rows-2, cols-2) view of z shifted by (di, dj) in {-1, 0, 1}."""
    rows, cols = z.shape
    return z[1 + di : rows - 1 + di, 1 + dj : cols - 1 + dj]


def _with_border(interior: NDArray[np.float64], shape: tuple[int, ...]) -> NDArray[np.float64]:
    out = np.full(shape, np.nan, dtype=np.float64)
    if shape[0] >= 3 and shape[1] >= 3:
        out[1:-1, 1:-1] = interior
    return out


def horn_gradient(
    elevation_m: ArrayLike, cell_size_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(dz/dx, dz/dy): the gradient east and north by Horn's (1981) 3 x 3 kernel.

    With rows increasing north, dz/dx = [(c + 2f + i) - (a + 2d + g)] / (8 cell)
    and dz/dy = [(g + 2h + i) - (a + 2b + c)] / (8 cell), where the window is
    a b c / d e f / g h i with row i-1 (south) on top. NaN on the border, at
    NaN cells and next to them.
    """
    z = _as_grid(elevation_m)
    cell = _check_cell(cell_size_m)
    if z.shape[0] < 3 or z.shape[1] < 3:
        nan = np.full(z.shape, np.nan)
        return nan, nan.copy()
    east = _window(z, -1, 1) + 2.0 * _window(z, 0, 1) + _window(z, 1, 1)
    west = _window(z, -1, -1) + 2.0 * _window(z, 0, -1) + _window(z, 1, -1)
    north = _window(z, 1, -1) + 2.0 * _window(z, 1, 0) + _window(z, 1, 1)
    south = _window(z, -1, -1) + 2.0 * _window(z, -1, 0) + _window(z, -1, 1)
    scale = 1.0 / (8.0 * cell)
    # Each component skips some of the window (dz/dx its middle column, dz/dy
    # its middle row); like gdaldem, any NaN in the 3 x 3 window gives NaN.
    window_nan = np.isnan(east + west + north + south + _window(z, 0, 0))
    return (
        _with_border(np.where(window_nan, np.nan, (east - west) * scale), z.shape),
        _with_border(np.where(window_nan, np.nan, (north - south) * scale), z.shape),
    )


def horn_slope_rad(elevation_m: ArrayLike, cell_size_m: float) -> NDArray[np.float64]:
    """Slope angle atan(|grad z|) from Horn's gradient, radians (GDAL `slope`)."""
    dzdx, dzdy = horn_gradient(elevation_m, cell_size_m)
    return np.arctan(np.hypot(dzdx, dzdy))


def roughness_range_m(elevation_m: ArrayLike) -> NDArray[np.float64]:
    """GDAL `roughness`: the largest minus the smallest elevation in the 3 x 3
    window (Wilson et al. 2007, as implemented by gdaldem), metres. NaN on the
    border and where the window holds a NaN. Orientation-independent."""
    z = _as_grid(elevation_m)
    if z.shape[0] < 3 or z.shape[1] < 3:
        return np.full(z.shape, np.nan)
    windows = [_window(z, di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)]
    # np.maximum / np.minimum propagate NaN, which is what makes a NaN in the
    # window give NaN, as gdaldem does with nodata.
    high = np.maximum.reduce(windows)
    low = np.minimum.reduce(windows)
    return _with_border(high - low, z.shape)


def hillshade(
    elevation_m: ArrayLike,
    cell_size_m: float,
    azimuth_deg: float = 315.0,
    altitude_deg: float = 45.0,
    row0_is_south: bool = True,
) -> NDArray[np.float64]:
    """Shaded relief by GDAL's formula (gdaldem hillshade, Horn gradient, z = 1).

    With p = dz/dx (east), q = dz/dy (north), the light coming from azimuth A
    (clockwise from north) at altitude H, the cosine of incidence is
    cos_i = (sin H - p sin A cos H - q cos A cos H) / sqrt(1 + p^2 + q^2),
    and the value is 1 + 254 * cos_i where cos_i > 0, else 1.

    Returns float values in [1, 255] (GDAL's byte scale; GDAL stores 0 as
    nodata and rounds to bytes); NaN on the border and next to NaN.
    `row0_is_south=False` takes a north-up array (a GeoTIFF's row order) and
    returns the result in that same order.
    """
    z = _as_grid(elevation_m)
    if not row0_is_south:
        z = z[::-1, :]
    p, q = horn_gradient(z, cell_size_m)
    azimuth = np.deg2rad(float(azimuth_deg))
    altitude = np.deg2rad(float(altitude_deg))
    cos_i = (
        np.sin(altitude)
        - p * np.sin(azimuth) * np.cos(altitude)
        - q * np.cos(azimuth) * np.cos(altitude)
    ) / np.sqrt(1.0 + p * p + q * q)
    shade = np.where(np.isnan(cos_i), np.nan, 1.0 + 254.0 * np.clip(cos_i, 0.0, None))
    return shade[::-1, :] if not row0_is_south else shade
