"""Where TEMPEST may drive: passable cells (slope limit, no data, exclusion zones)
and the goal corridors that bound each leg of the search (section 2.10.2: the
intermediate goals reduce the spatial dimensions of the search).

All functions are vectorised over cells; loops run only over polygon edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from sunsync.datasets.terrain import Dem, horn_slope_rad

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)


def steep_mask(dem: Dem, max_slope_rad: float) -> BoolArray:
    """Cells whose Horn slope exceeds the limit, as `baseline.slope_cost` judges them
    (the undefined one-cell border counts as flat)."""
    slope = horn_slope_rad(dem.elevation_m, dem.cell_size_m)
    return np.asarray(np.nan_to_num(slope, nan=0.0) > max_slope_rad)


def polygons_mask(dem: Dem, polygons_xy_m: tuple[FloatArray, ...] | list[FloatArray]) -> BoolArray:
    """Cells whose centre lies inside any polygon (even-odd rule; vertices in map metres,
    the ring closed implicitly)."""
    xs, ys = dem.cell_centres_xy_m()
    inside_any = np.zeros(dem.shape, dtype=bool)
    for polygon in polygons_xy_m:
        p = np.asarray(polygon, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
            raise ValueError(f"an exclusion polygon needs >= 3 (x_m, y_m) vertices; got {p.shape}")
        inside = np.zeros(dem.shape, dtype=bool)
        for (x0, y0), (x1, y1) in zip(p, np.roll(p, -1, axis=0), strict=True):
            crosses = (y0 > ys) != (y1 > ys)
            with np.errstate(divide="ignore", invalid="ignore"):
                x_at = x0 + (ys - y0) * (x1 - x0) / (y1 - y0)
            inside ^= crosses & (xs < x_at)
        inside_any |= inside
    return inside_any


def distance_to_segment_m(dem: Dem, a_xy_m: FloatArray, b_xy_m: FloatArray) -> FloatArray:
    """Distance from every cell centre to the segment a-b, metres."""
    xs, ys = dem.cell_centres_xy_m()
    a = np.asarray(a_xy_m, dtype=np.float64)
    ab = np.asarray(b_xy_m, dtype=np.float64) - a
    length2 = float(ab @ ab)
    px, py = xs - a[0], ys - a[1]
    u = np.clip((px * ab[0] + py * ab[1]) / length2, 0.0, 1.0) if length2 > 0 else 0.0 * px
    return np.asarray(np.hypot(px - u * ab[0], py - u * ab[1]))


@dataclass(frozen=True)
class Passability:
    """Why each cell can or cannot be entered."""

    steep: BoolArray  # above the slope limit
    nodata: BoolArray
    excluded: BoolArray  # inside an operator's exclusion polygon

    @property
    def passable(self) -> BoolArray:
        return np.asarray(~(self.steep | self.nodata | self.excluded))

    def reason(self, i: int, j: int) -> str:
        """Why cell (i, j) is impassable, for error messages ('' when it is passable)."""
        if self.nodata[i, j]:
            return "no data in the DEM"
        if self.excluded[i, j]:
            return "inside an exclusion polygon"
        if self.steep[i, j]:
            return "slope above max_slope_deg"
        return ""


def passability(
    dem: Dem, max_slope_rad: float, polygons_xy_m: tuple[FloatArray, ...]
) -> Passability:
    return Passability(
        steep=steep_mask(dem, max_slope_rad),
        nodata=np.asarray(dem.nodata),
        excluded=polygons_mask(dem, polygons_xy_m),
    )


def corridor_cells(
    dem: Dem, a_xy_m: FloatArray, b_xy_m: FloatArray, corridor_m: float, passable: BoolArray
) -> NDArray[np.intp]:
    """Flat indices (row-major, ascending) of the passable cells within `corridor_m` of
    the segment a-b. The cells holding a and b are always members when passable."""
    near = distance_to_segment_m(dem, a_xy_m, b_xy_m) <= corridor_m
    ends = np.array([a_xy_m, b_xy_m], dtype=np.float64)
    i, j = dem.cell_of(ends[:, 0], ends[:, 1])
    near[i, j] = True
    return np.flatnonzero(near & passable)


def connected(mask: BoolArray, a_ij: tuple[int, int], b_ij: tuple[int, int]) -> bool:
    """Whether a and b lie in the same 8-connected component of `mask`."""
    labels, _ = ndimage.label(mask, structure=EIGHT_CONNECTED)
    la, lb = labels[a_ij], labels[b_ij]
    return bool(la != 0 and la == lb)
