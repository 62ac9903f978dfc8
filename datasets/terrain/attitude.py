"""Terrain slope under a vehicle: the DEM's Horn gradient interpolated at a
position and resolved along and across a heading. The planner uses it for
locomotion power and panel tilt, the kinematic world for the true attitude."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sunsync.datasets.terrain.dem import Dem
from sunsync.datasets.terrain.metrics import horn_gradient

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TerrainSlopes:
    dzdx: Dem  # the gradient grids, on the DEM's grid, so Dem's bilinear lookup serves them
    dzdy: Dem

    @classmethod
    def of(cls, dem: Dem) -> TerrainSlopes:
        gx, gy = horn_gradient(dem.elevation_m, dem.cell_size_m)
        # Horn leaves the one-cell border undefined; there the edge cell's neighbour stands in.
        gx = _fill_border(gx)
        gy = _fill_border(gy)
        return cls(
            dataclasses.replace(dem, elevation_m=gx), dataclasses.replace(dem, elevation_m=gy)
        )

    def along_across_rad(
        self, x_m: ArrayLike, y_m: ArrayLike, yaw_rad: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Slope angles along the heading (positive climbs) and across it (positive: the
        ground rises to the left)."""
        gx = np.nan_to_num(self.dzdx.elevation_at(x_m, y_m))
        gy = np.nan_to_num(self.dzdy.elevation_at(x_m, y_m))
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        return np.arctan(gx * c + gy * s), np.arctan(-gx * s + gy * c)


def _fill_border(g: FloatArray) -> FloatArray:
    out = np.array(g, dtype=np.float64)
    if min(out.shape) < 3:
        return np.nan_to_num(out)
    out[0, :], out[-1, :] = out[1, :], out[-2, :]
    out[:, 0], out[:, -1] = out[:, 1], out[:, -2]
    return np.nan_to_num(out)
