"""The navigator's cost grid over a whole drive: the rolling traversability map
(perception, 24 m around the rover) pasted into a fixed grid that spans start and
goal, so that D* (one grid for the whole drive, section 2.9.1) keeps what the rover
has seen after it has scrolled out of the rolling map, and plans optimistically
(unseen: free-terrain cost, certainty 0; section 2.9) through what it has not.

Laser virtual-bumper returns (section 2.9) are pessimistic range data: the cells
they fall in are impassable with full certainty, and stay so (stereo missed them).

The navigator plans in configuration space: impassable cells (certainty-blended
effective cost, `navigation.arcs.LocalMap.effective_cost`, infinite) grown so that
they stand the rover's half-width plus a clearance off an obstacle (`inflate_m`: less
the reach of perception's patches, which already mark the cells round it;
`closed_loop.cspace_growth_m`); passable cells keep their own
cost. D*'s cost-to-goal from an arc's end then keeps the whole rover clear, in the
same units as the arc's own cost when the arc is swept with the rover's centre line
(a footprint of the body's length and no width). Sweeping the full footprint over
the raw map instead priced the worst cell under the body on the arc but only the
centre cell on D*'s path, so the shortest arc always won and the rover weaved. The
grown grid is refreshed only around the cells that changed.

Beyond the grown walls a clearance cost falls linearly from `clearance_cost` at the
wall to nothing `clearance_m` away (assumed, like a costmap's inflation decay): D*'s
paths then run down the middle of gaps and keep off walls, so that the rover, which
turns no tighter than 2.5 m, meets them with room to swerve; on the bare grown grid
the optimal path grazed every wall and the arcs that followed it ran into dead ends.

A cell counts as impassable only once its certainty reaches `impassable_certainty`;
below, it costs `doubtful_cost` (finite), blended toward free terrain by its
certainty, and that cost is grown by the half-width too (so that the rover gives a
doubtful obstacle room while still far enough away to swerve). Single far views
(QVGA stereo at 12 m: ~0.6 m of range noise, ~8 cm of height noise at grazing
incidence) otherwise leave scattered "impassable" cells that, grown by the rover's
half-width, close every arc.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt
from sunsync.navigation.arcs import LocalMap
from sunsync.perception.traversability import TraversabilityMap

FloatArray = NDArray[np.float64]


class CourseGrid:
    """Cost and certainty on cells aligned with the traversability map's (origin a
    whole number of cells), row r / column c covering origin + ((c, r) + [0, 1)) cell."""

    def __init__(
        self,
        origin_xy_m: tuple[float, float],
        shape: tuple[int, int],
        cell_m: float,
        c_min: float,
        inflate_m: float,
        impassable_certainty: float = 0.0,
        doubtful_cost: float = math.inf,
        clearance_m: float = 0.0,
        clearance_cost: float = 0.0,
    ) -> None:
        self.origin_xy_m = origin_xy_m
        self.clearance_m = clearance_m
        self.clearance_cost = clearance_cost
        self.impassable_certainty = impassable_certainty
        self.doubtful_cost = doubtful_cost
        self.cell_m = cell_m
        self.c_min = c_min
        self.cost = np.full(shape, c_min)
        self.certainty = np.zeros(shape)
        self.laser_blocked = np.zeros(shape, dtype=np.bool_)
        self.cspace = np.full(shape, c_min)
        k = math.ceil(inflate_m / cell_m)
        offs = np.arange(-k, k + 1)
        disc = np.hypot(*np.meshgrid(offs, offs, indexing="ij")) * cell_m <= inflate_m
        self._kernel = disc.astype(np.uint8)
        self._k = k
        self._k_clear = math.ceil(clearance_m / cell_m) if clearance_cost > 0 else 0

    @classmethod
    def spanning(
        cls,
        points_xy_m: FloatArray,
        margin_m: float,
        cell_m: float,
        c_min: float,
        inflate_m: float,
        impassable_certainty: float = 0.0,
        doubtful_cost: float = math.inf,
        clearance_m: float = 0.0,
        clearance_cost: float = 0.0,
    ) -> CourseGrid:
        """The grid over the points' bounding box grown by `margin_m`."""
        p = np.asarray(points_xy_m, dtype=np.float64).reshape(-1, 2)
        lo = np.floor((p.min(axis=0) - margin_m) / cell_m)
        hi = np.ceil((p.max(axis=0) + margin_m) / cell_m)
        cols, rows = (int(v) for v in hi - lo)
        origin = (float(lo[0] * cell_m), float(lo[1] * cell_m))
        return cls(
            origin,
            (rows, cols),
            cell_m,
            c_min,
            inflate_m,
            impassable_certainty,
            doubtful_cost,
            clearance_m,
            clearance_cost,
        )

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.cost.shape[0]), int(self.cost.shape[1]))

    def cell_of(self, xy_m: tuple[float, float]) -> tuple[int, int]:
        """(row, col) of a point, clipped onto the grid."""
        c = math.floor((xy_m[0] - self.origin_xy_m[0]) / self.cell_m)
        r = math.floor((xy_m[1] - self.origin_xy_m[1]) / self.cell_m)
        return min(max(r, 0), self.shape[0] - 1), min(max(c, 0), self.shape[1] - 1)

    def paste(self, trav: TraversabilityMap) -> None:
        """Copy the rolling map's seen cells (certainty > 0) where the grids overlap."""
        if not math.isclose(trav.params.cell_m, self.cell_m):
            raise ValueError(
                f"traversability cells of {trav.params.cell_m} m do not match the course "
                f"grid's {self.cell_m} m; build the grid with the map's cell size"
            )
        cost, cert = trav.cost_and_certainty()
        dc = round((trav.origin_xy_m[0] - self.origin_xy_m[0]) / self.cell_m)
        dr = round((trav.origin_xy_m[1] - self.origin_xy_m[1]) / self.cell_m)
        rows, cols = self.shape
        r0, r1 = max(dr, 0), min(dr + cost.shape[0], rows)
        c0, c1 = max(dc, 0), min(dc + cost.shape[1], cols)
        if r0 >= r1 or c0 >= c1:
            return
        src = (slice(r0 - dr, r1 - dr), slice(c0 - dc, c1 - dc))
        dst = (slice(r0, r1), slice(c0, c1))
        seen = cert[src] > 0
        self.cost[dst] = np.where(seen, cost[src], self.cost[dst])
        self.certainty[dst] = np.where(seen, cert[src], self.certainty[dst])
        self._refresh(r0, r1, c0, c1)

    def block(self, xy_m: FloatArray, radius_m: float) -> int:
        """Mark the cells within `radius_m` of each point impassable; returns how many
        cells were newly blocked."""
        p = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        k = math.ceil(radius_m / self.cell_m)
        offs = np.arange(-k, k + 1)
        dr, dc = (a.ravel() for a in np.meshgrid(offs, offs, indexing="ij"))
        keep = np.hypot(dr, dc) * self.cell_m <= radius_m + 0.5 * self.cell_m
        dr, dc = dr[keep], dc[keep]
        c = np.floor((p[:, 0] - self.origin_xy_m[0]) / self.cell_m).astype(np.int64)
        r = np.floor((p[:, 1] - self.origin_xy_m[1]) / self.cell_m).astype(np.int64)
        rr, cc = (r[:, None] + dr).ravel(), (c[:, None] + dc).ravel()
        inside = (rr >= 0) & (rr < self.shape[0]) & (cc >= 0) & (cc < self.shape[1])
        flat = np.unique(rr[inside] * self.shape[1] + cc[inside])
        rr, cc = np.divmod(flat, self.shape[1])
        fresh = int(np.count_nonzero(~self.laser_blocked[rr, cc]))
        self.laser_blocked[rr, cc] = True
        if rr.size:
            self._refresh(int(rr.min()), int(rr.max()) + 1, int(cc.min()), int(cc.max()) + 1)
        return fresh

    def effective_cost(self) -> FloatArray:
        """Certainty-blended cost (`LocalMap.effective_cost`), laser-blocked cells inf."""
        return self._effective(slice(None), slice(None))

    def _doubtful(self, rows: slice, cols: slice) -> NDArray[np.bool_]:
        """Impassable by its metrics, but not yet certain enough to be a wall."""
        cost, cert = self.cost[rows, cols], self.certainty[rows, cols]
        return np.asarray(np.isinf(cost) & (cert < self.impassable_certainty))

    def _effective(self, rows: slice, cols: slice) -> FloatArray:
        cost, cert = self.cost[rows, cols], self.certainty[rows, cols]
        cost = np.where(self._doubtful(rows, cols), self.doubtful_cost, cost)
        local = LocalMap(cost, cert, (0.0, 0.0), 1.0, self.c_min)
        return np.where(self.laser_blocked[rows, cols], np.inf, local.effective_cost())

    def _refresh(self, r0: int, r1: int, c0: int, c1: int) -> None:
        """Recompute the grown cost of the cells within reach of rows r0:r1, cols c0:c1:
        a change moves walls up to the growth radius away, and clearance costs up to
        the clearance beyond those."""
        k, kc, (rows, cols) = self._k, self._k_clear, self.shape
        a0, a1 = max(r0 - k - kc, 0), min(r1 + k + kc, rows)  # cells whose value may change
        b0, b1 = max(c0 - k - kc, 0), min(c1 + k + kc, cols)
        s0, s1 = max(a0 - kc - k, 0), min(a1 + kc + k, rows)  # the cells they read
        t0, t1 = max(b0 - kc - k, 0), min(b1 + kc + k, cols)
        rs, cs = slice(s0, s1), slice(t0, t1)
        eff = self._effective(rs, cs)
        near = _disc_max(np.isinf(eff).view(np.uint8), self._kernel, cv2.BORDER_CONSTANT) > 0
        doubt = np.where(self._doubtful(rs, cs), eff, self.c_min)
        doubt_near = _disc_max(doubt, self._kernel, cv2.BORDER_REPLICATE)
        grown = np.maximum(eff, doubt_near)
        if kc and near.any():
            wall_m = distance_transform_edt(~near, sampling=self.cell_m)
            grown += self.clearance_cost * np.clip(1.0 - wall_m / self.clearance_m, 0.0, 1.0)
        grown = np.where(near, np.inf, grown)
        self.cspace[a0:a1, b0:b1] = grown[a0 - s0 : a1 - s0, b0 - t0 : b1 - t0]

    def local_map(self, goal_xy_m: tuple[float, float], goal_radius_m: float) -> LocalMap:
        """The navigator's view: the grown cost, as certain (it is already blended).
        Within `goal_radius_m` of the goal nothing is a wall (impassable costs
        `doubtful_cost`): the rover stops on entering that disc, and D* has no edge
        into an impassable cell, so a small rock on the goal would make it unreachable."""
        cost = self.cspace.copy()
        r0, c0 = self.cell_of((goal_xy_m[0] - goal_radius_m, goal_xy_m[1] - goal_radius_m))
        r1, c1 = self.cell_of((goal_xy_m[0] + goal_radius_m, goal_xy_m[1] + goal_radius_m))
        rr, cc = np.mgrid[r0 : r1 + 1, c0 : c1 + 1]
        x = self.origin_xy_m[0] + (cc + 0.5) * self.cell_m - goal_xy_m[0]
        y = self.origin_xy_m[1] + (rr + 0.5) * self.cell_m - goal_xy_m[1]
        disc = (np.hypot(x, y) <= goal_radius_m) & np.isinf(cost[rr, cc])
        cost[rr[disc], cc[disc]] = self.doubtful_cost if np.isfinite(self.doubtful_cost) else 1e6
        return LocalMap(cost, np.ones(self.shape), self.origin_xy_m, self.cell_m, self.c_min)


def _disc_max(
    values: NDArray[np.uint8] | NDArray[np.float64], kernel: NDArray[np.uint8], border: int
) -> NDArray[Any]:
    """The maximum over a symmetric footprint about each cell (scipy's `maximum_filter`
    with that footprint; OpenCV's dilation, ~10-30x faster on these grids and equal
    to it). `border`: BORDER_CONSTANT pads with 0, BORDER_REPLICATE with the edge."""
    return np.asarray(cv2.dilate(values, kernel, borderType=border, borderValue=0))
