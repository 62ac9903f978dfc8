"""GeoTIFF in and out (rasterio): reprojection onto the local `map` grid on
load, atomic float32 export."""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
import rasterio
import rasterio.errors
from numpy.typing import NDArray
from rasterio.crs import CRS as RioCRS
from rasterio.transform import Affine
from sunsync.datasets.bodies import BODY_CONSTANTS, Body
from sunsync.datasets.errors import DemError, SunsyncError
from sunsync.datasets.terrain.dem import Dem, bilinear_at_indices, local_crs

# A reprojected grid larger than this is almost surely a wrong cell size or a
# global raster; refuse it rather than allocate gigabytes. 10^8 cells is 800 MB
# of float64.
_MAX_CELLS = 100_000_000

# Relative tolerance on the source ellipsoid's semi-major axis against the
# body's mean radius: WGS84's 6378.137 km is 0.11 % above Earth's mean radius,
# the Moon is 3.7 times smaller, so 2 % separates bodies and nothing else.
_BODY_RADIUS_RTOL = 0.02

# Snap footprint edges that lie within this fraction of a cell of a grid line
# onto it, so that round-off in the bounds transform adds no sliver rows.
_EDGE_SNAP_CELLS = 1e-6


def _grid_over(
    bounds_xy_m: tuple[float, float, float, float], cell_size_m: float
) -> tuple[int, int, int, int]:
    """(i0, j0, rows, cols) of the cell-centre-aligned grid (centres at integer
    multiples of the cell size, so the map origin is a cell centre) whose cells
    cover the bounds (left, bottom, right, top)."""
    left, bottom, right, top = bounds_xy_m
    j0 = math.floor(left / cell_size_m + 0.5 + _EDGE_SNAP_CELLS)
    j1 = math.ceil(right / cell_size_m - 0.5 - _EDGE_SNAP_CELLS)
    i0 = math.floor(bottom / cell_size_m + 0.5 + _EDGE_SNAP_CELLS)
    i1 = math.ceil(top / cell_size_m - 0.5 - _EDGE_SNAP_CELLS)
    return i0, j0, max(i1 - i0 + 1, 1), max(j1 - j0 + 1, 1)


def reproject_to_grid(
    source_north_up: NDArray[np.float64],
    src_transform: Affine,
    src_crs: pyproj.CRS,
    grid_crs: pyproj.CRS,
    cell_size_m: float,
    what: str,
) -> tuple[NDArray[np.float64], tuple[float, float]]:
    """Bilinear resampling of a raster (NaN nodata, any affine `src_transform`)
    onto a cell-centre-aligned grid in `grid_crs` covering its footprint.

    Every destination cell centre is transformed exactly (pyproj, vectorised)
    into the source CRS and sampled bilinearly between source pixel centres
    (`bilinear_at_indices`: NaN if a weighted neighbour is NaN, edge value
    held in the outer half pixel, NaN outside the source). GDAL's warper is
    not used: its approximate transformer shifts samples by up to 0.125 source
    pixel, which on a sloping DEM is a height error.

    Returns (elevation with row 0 south, origin_xy_m of cell [0, 0]).
    `what` names the input in error messages.
    """
    if not (np.isfinite(cell_size_m) and cell_size_m > 0.0):
        raise DemError(f"{what}: cell_size_m={cell_size_m!r} must be a positive finite number")
    rows_src, cols_src = source_north_up.shape
    t = src_transform
    src_x = [t.a * c + t.b * r + t.c for c in (0, cols_src) for r in (0, rows_src)]
    src_y = [t.d * c + t.e * r + t.f for c in (0, cols_src) for r in (0, rows_src)]
    to_grid = pyproj.Transformer.from_crs(src_crs, grid_crs, always_xy=True)
    try:
        bounds = to_grid.transform_bounds(
            min(src_x), min(src_y), max(src_x), max(src_y), densify_pts=21
        )
    except pyproj.exceptions.ProjError as exc:
        raise DemError(
            f"{what}: its footprint cannot be projected onto the local grid: {exc}"
        ) from None
    if not all(np.isfinite(bounds)):
        raise DemError(
            f"{what}: its footprint cannot be projected onto the local grid "
            f"(bounds {bounds}); is the origin on the same body?"
        )
    i0, j0, rows, cols = _grid_over(bounds, cell_size_m)
    if rows * cols > _MAX_CELLS:
        raise DemError(
            f"{what}: reprojected at cell_size_m={cell_size_m} it would be {rows} x {cols} "
            f"cells (> {_MAX_CELLS}); crop the raster or use a larger cell size"
        )
    x = (j0 + np.arange(cols, dtype=np.float64)) * cell_size_m
    y = (i0 + np.arange(rows, dtype=np.float64)) * cell_size_m
    xx, yy = np.meshgrid(x, y, indexing="xy")  # row 0 south
    to_source = pyproj.Transformer.from_crs(grid_crs, src_crs, always_xy=True)
    sx, sy = to_source.transform(xx, yy, errcheck=False)
    sx = np.asarray(sx, dtype=np.float64)
    sy = np.asarray(sy, dtype=np.float64)
    if src_crs.is_geographic:
        # pyproj returns longitudes in [-180, 180); bring them into the
        # source's own range (a lunar DEM is often on 0..360).
        west = min(src_x)
        sx = west + np.mod(sx - west, 360.0)
    inverse = ~src_transform  # source CRS -> (column, row) of pixel edges
    col = inverse.a * sx + inverse.b * sy + inverse.c
    row = inverse.d * sx + inverse.e * sy + inverse.f
    elevation = bilinear_at_indices(
        np.asarray(source_north_up, dtype=np.float64), row - 0.5, col - 0.5
    )
    elevation = np.where(np.isfinite(elevation), elevation, np.nan)  # inf from failed points
    return elevation, (j0 * cell_size_m, i0 * cell_size_m)


def _north_up(west: float, north: float, cell: float) -> Affine:
    """The north-up transform of a grid whose top-left corner is (west, north)."""
    return Affine(cell, 0.0, west, 0.0, -cell, north)


def _check_body(crs: pyproj.CRS, body: Body, path: Path) -> None:
    """Refuse a source CRS whose ellipsoid is clearly another body's."""
    ellipsoid = crs.ellipsoid
    if ellipsoid is None:
        return
    radius_m = BODY_CONSTANTS[body].mean_radius_m
    if abs(ellipsoid.semi_major_metre - radius_m) > _BODY_RADIUS_RTOL * radius_m:
        raise DemError(
            f"{path}: its CRS is on an ellipsoid of semi-major axis "
            f"{ellipsoid.semi_major_metre:.0f} m, not on {body.name} (mean radius "
            f"{radius_m:.0f} m); pass the body the DEM belongs to"
        )


def load_geotiff(
    path: str | os.PathLike[str],
    body: Body,
    origin_lat_deg: float,
    origin_lon_deg: float,
    cell_size_m: float,
) -> Dem:
    """Read band 1 of a GeoTIFF and reproject it (bilinear) onto the local AEQD
    grid centred at the origin (`local_crs`), with cell centres at integer
    multiples of `cell_size_m` (so the map origin is a cell centre) and cells
    covering the source's footprint. Cells outside the source, and source
    nodata, become nodata. Elevations are kept as stored (no vertical datum
    change).

    Raises DemError naming the file when it cannot be read, has no CRS, is on
    another body, or is all nodata.
    """
    path = Path(path)
    cell = float(cell_size_m)
    if not (np.isfinite(cell) and cell > 0.0):
        raise DemError(f"{path}: cell_size_m={cell_size_m!r} must be a positive finite number")
    try:
        with rasterio.open(path) as src:
            src_crs = src.crs
            src_transform = src.transform
            band = src.read(1, masked=True)
    except (rasterio.errors.RasterioError, OSError) as exc:
        raise DemError(f"cannot read GeoTIFF {path}: {exc}") from None
    if src_crs is None:
        raise DemError(
            f"GeoTIFF has no CRS; {path} must carry a georeference (set one with "
            f"`gdal_edit.py -a_srs EPSG:xxxx {path}`)"
        )
    source = np.ma.filled(band.astype(np.float64), np.nan)
    if not np.isfinite(source).any():
        raise DemError(f"{path}: band 1 is all nodata; nothing to load")
    source_crs = pyproj.CRS.from_wkt(src_crs.to_wkt())
    _check_body(source_crs, body, path)
    grid_crs = local_crs(body, origin_lat_deg, origin_lon_deg)
    elevation, origin = reproject_to_grid(
        source, src_transform, source_crs, grid_crs, cell, f"GeoTIFF {path}"
    )
    if not np.isfinite(elevation).any():
        raise DemError(
            f"{path}: all nodata after reprojection onto a {cell} m grid; "
            f"use a cell size smaller than the raster"
        )
    return Dem(
        elevation_m=elevation,
        cell_size_m=cell,
        origin_xy_m=origin,
        crs_wkt=grid_crs.to_wkt(),
        nodata=~np.isfinite(elevation),
    )


def write_geotiff(dem: Dem, path: str | os.PathLike[str]) -> None:
    """Write the DEM as a north-up float32 GeoTIFF in its local CRS, nodata
    NaN, deflate-compressed. Atomic: written to a temporary file in the same
    folder, then moved over `path` with os.replace."""
    write_band_stack(dem, path, [dem.elevation_m.astype(np.float32)], 1, "float32", nodata=np.nan)


def write_band_stack(
    dem: Dem,
    path: str | os.PathLike[str],
    bands: Iterable[NDArray[Any]],
    count: int,
    dtype: str,
    *,
    nodata: float | None = None,
    descriptions: Sequence[str] | None = None,
    error: type[SunsyncError] = DemError,
) -> None:
    """Write `count` bands (each on the DEM's grid, row 0 south; streamed, so a long
    stack need not fit in memory at once) as one north-up GeoTIFF in
    the DEM's CRS, deflate-compressed, with optional band descriptions. Atomic: a
    temporary file in the same folder, then os.replace; a failure raises `error`
    naming the file and leaves nothing behind."""
    path = Path(path)
    rows, cols = dem.shape
    xmin, _, _, ymax = dem.extent_xy_m
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise error(f"cannot write GeoTIFF {path}: {exc}; does its folder exist?") from None
    os.close(fd)
    try:
        with rasterio.open(
            tmp_name,
            "w",
            driver="GTiff",
            height=rows,
            width=cols,
            count=count,
            dtype=dtype,
            crs=RioCRS.from_wkt(dem.crs_wkt),
            transform=_north_up(xmin, ymax, dem.cell_size_m),
            nodata=nodata,
            compress="deflate",
        ) as dst:
            for k, band in enumerate(bands, start=1):
                dst.write(np.asarray(band)[::-1, :], k)
                if descriptions is not None:
                    dst.set_band_description(k, descriptions[k - 1])
        os.chmod(tmp_name, 0o644)  # mkstemp makes it 0600
        os.replace(tmp_name, path)
    except (rasterio.errors.RasterioError, OSError) as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise error(f"cannot write GeoTIFF {path}: {exc}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise
