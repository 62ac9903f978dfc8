"""Lighting maps out as a GeoTIFF stack (rasterio): one band per time."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from sunsync.datasets.lighting.maps import LightingMaps
from sunsync.datasets.lighting.shadows import LightingError
from sunsync.datasets.terrain import Dem
from sunsync.datasets.terrain.geotiff import write_band_stack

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
    if what == "shadow":
        bands = (maps.shadowed[k].astype(np.uint8) for k in range(n_times))
    else:
        bands = (maps.cos_incidence(k) for k in range(n_times))
    write_band_stack(
        dem,
        path,
        bands,
        n_times,
        "uint8" if what == "shadow" else "float32",
        descriptions=[iso_utc(int(t)) for t in maps.t_ns],
        error=LightingError,
    )
