"""The lighting maps record: what the planner and the simulator read."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sunsync.datasets.terrain import Dem


def _no_flags() -> NDArray[np.bool_]:
    return np.zeros((0, 0), dtype=np.bool_)


@dataclass(frozen=True, eq=False)
class LightingMaps:
    """Terrain lighting of a DEM (on its grid, row 0 south) at T times.

    `shadowed[k, i, j]` is True where terrain hides the Sun from cell (i, j)'s
    centre at time k (or the Sun is below the horizon). `sun_enu[k]` is the unit
    vector to the Sun in `map` at the DEM centre; `normal_enu` holds each cell's
    upward unit surface normal, so the incidence on the ground is their dot product.

    `unreliable[i, j]` (rows, cols) flags cells whose lighting is not to be
    trusted: nodata or next to it (no normal), or within the "margin" edge
    model's margin (terrain off the map may shadow them). Left out, it is all
    False. `shadowed` is a plain (T, rows, cols) bool array in memory (288 MB
    for 1000 x 1000 x 288); the disk cache stores it bit-packed.
    """

    t_ns: NDArray[np.int64]  # (T,)
    sun_enu: NDArray[np.float64]  # (T, 3)
    shadowed: NDArray[np.bool_]  # (T, rows, cols)
    normal_enu: NDArray[np.float32]  # (rows, cols, 3)
    unreliable: NDArray[np.bool_] = field(default_factory=_no_flags)  # (rows, cols)

    def __post_init__(self) -> None:
        if self.unreliable.size == 0:
            object.__setattr__(
                self, "unreliable", np.zeros(self.normal_enu.shape[:2], dtype=np.bool_)
            )

    def cos_incidence(self, k: int) -> NDArray[np.float32]:
        """Cosine of the Sun's incidence on the local surface at time index k; 0 in shadow."""
        cos = np.einsum("ijc,c->ij", self.normal_enu, self.sun_enu[k].astype(np.float32))
        return np.where(self.shadowed[k], np.float32(0.0), np.clip(cos, 0.0, 1.0)).astype(
            np.float32
        )

    def shadowed_at(self, dem: Dem, t_ns: ArrayLike, xy_m: ArrayLike) -> NDArray[np.bool_]:
        """Whether terrain shadows each position at each time: the map nearest in time, the
        cell under the point. `t_ns` is (..., N) over the N points of `xy_m` (N, 2)."""
        t = np.asarray(t_ns, dtype=np.int64)
        xy = np.asarray(xy_m, dtype=np.float64)
        hi = np.clip(np.searchsorted(self.t_ns, t), 1, len(self.t_ns) - 1)
        k = np.where(np.abs(self.t_ns[hi - 1] - t) <= np.abs(self.t_ns[hi] - t), hi - 1, hi)
        i, j = dem.cell_of(xy[..., 0], xy[..., 1])
        i = np.clip(i, 0, dem.shape[0] - 1)
        j = np.clip(j, 0, dem.shape[1] - 1)
        return np.asarray(self.shadowed[k, i, j], dtype=bool)
