"""Lighting maps out as a GeoTIFF stack (rasterio): one band per time."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np
import rasterio
import rasterio.errors
from rasterio.crs import CRS as RioCRS
from rasterio.transform import Affine
from sunsync.datasets.lighting.maps import LightingMaps
from sunsync.datasets.lighting.shadows import LightingError
from sunsync.datasets.terrain import Dem

EXPORTS = ("shadow", "incidence")


def iso_utc(t_ns: int) -> str:
    """ISO 8601 UTC, seconds unless the time has a fraction: 2001-07-19T00:05:00Z."""
    t = int(t_ns)
    stamp = np.datetime64(t, "ns")
    if t % 1_000_000_000 == 0:
        return str(np.datetime_as_string(stamp, unit="s")) + "Z"
    return str(np.datetime_as_string(stamp, unit="ns")) + "Z"


def export_geotiff_stack(
    maps: LightingMaps, dem: Dem, path: str | os.PathLike[str], what: str = "shadow"
) -> None:
    """Write `maps` as a north-up GeoTIFF in the DEM's CRS with one band per
    time, band descriptions the ISO 8601 UTC times.

    `what="shadow"`: uint8, 1 where shadowed, 0 where lit. `what="incidence"`:
    float32 `cos_incidence` (0 in shadow). Rows are flipped (row 0 of the file
    is the north edge). Atomic: a temporary file in the same folder, then
    os.replace.
    """
    if what not in EXPORTS:
        raise LightingError(f"export what={what!r} is not one of {EXPORTS}")
    path = Path(path)
    rows, cols = dem.shape
    n_times = int(maps.t_ns.shape[0])
    if maps.shadowed.shape != (n_times, rows, cols):
        raise LightingError(
            f"lighting maps of shape {maps.shadowed.shape} do not fit a DEM of shape "
            f"{(rows, cols)}; export the maps with the DEM they were computed on"
        )
    xmin, _, _, ymax = dem.extent_xy_m
    dtype = "uint8" if what == "shadow" else "float32"
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise LightingError(f"cannot write GeoTIFF {path}: {exc}; does its folder exist?") from None
    os.close(fd)
    try:
        with rasterio.open(
            tmp_name,
            "w",
            driver="GTiff",
            height=rows,
            width=cols,
            count=n_times,
            dtype=dtype,
            crs=RioCRS.from_wkt(dem.crs_wkt),
            transform=Affine(dem.cell_size_m, 0.0, xmin, 0.0, -dem.cell_size_m, ymax),
            compress="deflate",
        ) as dst:
            for k in range(n_times):  # one band per time
                if what == "shadow":
                    band = maps.shadowed[k].astype(np.uint8)
                else:
                    band = maps.cos_incidence(k)
                dst.write(band[::-1, :], k + 1)
                dst.set_band_description(k + 1, iso_utc(int(maps.t_ns[k])))
        os.chmod(tmp_name, 0o644)  # mkstemp makes it 0600
        os.replace(tmp_name, path)
    except (rasterio.errors.RasterioError, OSError) as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise LightingError(f"cannot write GeoTIFF {path}: {exc}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise
