"""Steering arcs scored over the local traversability map (paper Table 3, steps 5-7).

An arc is a constant-curvature path of base_link, whose radius is R_robot of Fig. 7
(ARCHITECTURE.md), so that the steering controller can execute it as commanded: at
least 2.5 m (section 3.1.2: the tightest arcs tested), or straight. Each arc is swept
over the rover's footprint: at every sample along it the footprint's cells are read
from the map, and the arc costs the sum over samples of step length x the worst
effective cell cost under the footprint there. A seen impassable cell makes the arc
infinite. Unseen cells (certainty 0) cost the free-terrain minimum, the optimism of
section 2.9; between, a cell's cost is blended toward that minimum as its certainty
falls. The total adds the D* cost-to-goal from the arc's end (step 6), in the same
units (cost per metre x metres), and the Navigator takes the least (step 7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

MIN_RADIUS_M = 2.5  # section 3.1.2: Hyperion's tightest commanded arc
#: Radii of the default set (assumed: Table 4 tested 2.5 to 20 m; 40 m is a gentle correction).
DEFAULT_RADII_M = (2.5, 3.5, 5.0, 7.5, 10.0, 15.0, 20.0, 40.0)
DEFAULT_LENGTHS_M = (3.0, 6.0)  # assumed: the stereo map reaches about 10 m (ARCHITECTURE.md)


@dataclass(frozen=True)
class Footprint:
    """The rover's outline in base_link: a rectangle `length_m` x `width_m` whose
    centre is `center_x_m` ahead of base_link."""

    length_m: float
    width_m: float
    center_x_m: float = 0.0

    def points(self, spacing_m: float) -> FloatArray:
        """Sample points (P, 2) covering the rectangle at most `spacing_m` apart."""
        nx = max(int(np.ceil(self.length_m / spacing_m)) + 1, 2)
        ny = max(int(np.ceil(self.width_m / spacing_m)) + 1, 2)
        xs = self.center_x_m + np.linspace(-self.length_m / 2, self.length_m / 2, nx)
        ys = np.linspace(-self.width_m / 2, self.width_m / 2, ny)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return np.column_stack([gx.ravel(), gy.ravel()])


@dataclass(frozen=True)
class ArcSet:
    """Arcs as (curvature 1/m, length m): + is a left turn, 0 straight."""

    curvature_1pm: FloatArray
    length_m: FloatArray

    @classmethod
    def default(
        cls,
        radii_m: tuple[float, ...] = DEFAULT_RADII_M,
        lengths_m: tuple[float, ...] = DEFAULT_LENGTHS_M,
    ) -> ArcSet:
        """Straight plus each radius turning left and right, at each length (no radii:
        straight only)."""
        if radii_m and min(radii_m) < MIN_RADIUS_M:
            raise ValueError(
                f"radius {min(radii_m)} m is tighter than Hyperion's {MIN_RADIUS_M} m minimum"
            )
        k = np.concatenate([[0.0], 1.0 / np.asarray(radii_m), -1.0 / np.asarray(radii_m)])
        kk, ll = np.meshgrid(k, np.asarray(lengths_m, dtype=np.float64), indexing="ij")
        return cls(kk.ravel(), ll.ravel())

    def __len__(self) -> int:
        return int(self.curvature_1pm.size)


def arc_poses(x_m: float, y_m: float, yaw_rad: float, arcs: ArcSet, samples: int) -> FloatArray:
    """Poses (n_arcs, samples, 3) = (x, y, yaw) at equal steps along each arc, from
    the start pose (excluded) to the arc's end (included)."""
    s = arcs.length_m[:, None] * (np.arange(1, samples + 1) / samples)[None, :]
    k = arcs.curvature_1pm[:, None]
    turn = k * s
    # sin(a + ks) - sin(a) over k, with its straight-line limit s cos(a) as k -> 0
    straight = np.abs(k) < 1e-9
    safe_k = np.where(straight, 1.0, k)
    dx = np.where(
        straight, s * np.cos(yaw_rad), (np.sin(yaw_rad + turn) - np.sin(yaw_rad)) / safe_k
    )
    dy = np.where(
        straight, s * np.sin(yaw_rad), (np.cos(yaw_rad) - np.cos(yaw_rad + turn)) / safe_k
    )
    return np.stack([x_m + dx, y_m + dy, yaw_rad + turn], axis=-1)


@dataclass(frozen=True)
class LocalMap:
    """Cost and certainty on a grid in `map`: cell (r, c) covers origin + ((c, r) +
    [0, 1)) x cell_m, as OccupancyGrid. Cost is >= c_min (free terrain) or inf
    (impassable); certainty is 0 (unseen) .. 1."""

    cost: FloatArray
    certainty: FloatArray
    origin_xy_m: tuple[float, float]
    cell_m: float
    c_min: float = 1.0

    def cells(
        self, xy: FloatArray
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
        """(row, col, inside) of points (..., 2)."""
        c = np.floor((xy[..., 0] - self.origin_xy_m[0]) / self.cell_m).astype(np.int64)
        r = np.floor((xy[..., 1] - self.origin_xy_m[1]) / self.cell_m).astype(np.int64)
        rows, cols = self.cost.shape
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        return np.clip(r, 0, rows - 1), np.clip(c, 0, cols - 1), inside

    def effective_cost(self) -> FloatArray:
        """Seen impassable stays inf; otherwise the cost blended toward c_min as the
        certainty falls (unseen: c_min, the optimism of section 2.9)."""
        q = np.clip(self.certainty, 0.0, 1.0)
        blended = self.c_min + q * (np.where(np.isinf(self.cost), 0.0, self.cost) - self.c_min)
        return np.where(np.isinf(self.cost) & (q > 0.0), np.inf, blended)


def arc_costs(
    local: LocalMap,
    x_m: float,
    y_m: float,
    yaw_rad: float,
    arcs: ArcSet,
    footprint: Footprint,
    sample_step_m: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Cost of each arc swept over the footprint (n_arcs,), and each arc's end pose
    (n_arcs, 3). Off-map cells are unseen (c_min)."""
    cost, ends = arc_costs_from(
        local, np.array([[x_m, y_m, yaw_rad]]), arcs, footprint, sample_step_m
    )
    return cost[0], ends[0]


def arc_costs_from(
    local: LocalMap,
    starts: FloatArray,
    arcs: ArcSet,
    footprint: Footprint,
    sample_step_m: float | None = None,
    effective: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """`arc_costs` from each of several start poses (N, 3) = (x, y, yaw): costs
    (N, n_arcs) and end poses (N, n_arcs, 3). Every arc is sampled `samples` times,
    the longest at most `sample_step_m` apart (default half a cell); `effective` is
    `local.effective_cost()` when the caller already has it."""
    step = sample_step_m or local.cell_m / 2.0
    samples = max(int(np.ceil(arcs.length_m.max() / step)), 1)
    pts = np.unique(footprint.points(local.cell_m / 2.0), axis=0)  # (P, 2)
    eff = local.effective_cost() if effective is None else effective
    return _sweep(
        np.ascontiguousarray(eff, dtype=np.float64),
        float(local.origin_xy_m[0]),
        float(local.origin_xy_m[1]),
        float(local.cell_m),
        float(local.c_min),
        np.ascontiguousarray(np.asarray(starts, dtype=np.float64).reshape(-1, 3)),
        np.ascontiguousarray(arcs.curvature_1pm, dtype=np.float64),
        np.ascontiguousarray(arcs.length_m, dtype=np.float64),
        samples,
        np.ascontiguousarray(pts, dtype=np.float64),
    )


@njit(cache=True)
def _arc_pose(x0: float, y0: float, yaw0: float, k: float, s: float) -> tuple[float, float, float]:
    """The pose `s` along the arc of curvature `k` from (x0, y0, yaw0), as `arc_poses`."""
    if abs(k) < 1e-9:
        return x0 + s * math.cos(yaw0), y0 + s * math.sin(yaw0), yaw0
    turn = k * s
    dx = (math.sin(yaw0 + turn) - math.sin(yaw0)) / k
    dy = (math.cos(yaw0) - math.cos(yaw0 + turn)) / k
    return x0 + dx, y0 + dy, yaw0 + turn


@njit(cache=True)
def _sweep(
    eff: FloatArray,
    ox: float,
    oy: float,
    cell: float,
    c_min: float,
    starts: FloatArray,
    curvature: FloatArray,
    length: FloatArray,
    samples: int,
    pts: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Per start and arc: sum over samples of step x the worst effective cost under the
    footprint (off-map: c_min); an infinite sample ends the arc's sweep early."""
    rows, cols = eff.shape
    n, a = starts.shape[0], curvature.size
    cost = np.empty((n, a))
    ends = np.empty((n, a, 3))
    for i in range(n):
        x0, y0, yaw0 = starts[i, 0], starts[i, 1], starts[i, 2]
        for j in range(a):
            k, ds = curvature[j], length[j] / samples
            total = 0.0
            for m in range(1, samples + 1):
                x, y, yaw = _arc_pose(x0, y0, yaw0, k, length[j] * (m / samples))
                c, s = math.cos(yaw), math.sin(yaw)
                worst = -np.inf
                for p in range(pts.shape[0]):
                    wx = x + c * pts[p, 0] - s * pts[p, 1]
                    wy = y + s * pts[p, 0] + c * pts[p, 1]
                    col = math.floor((wx - ox) / cell)
                    row = math.floor((wy - oy) / cell)
                    v = eff[row, col] if 0 <= row < rows and 0 <= col < cols else c_min
                    worst = max(worst, v)
                total += worst * ds
                if math.isinf(total):
                    break
            cost[i, j] = total
            ends[i, j, 0], ends[i, j, 1], ends[i, j, 2] = _arc_pose(x0, y0, yaw0, k, length[j])
    return cost, ends


def total_costs(arc_cost: FloatArray, cost_to_goal: FloatArray) -> FloatArray:
    """Table 3 step 6: arc cost plus the D* cost-to-goal from its end."""
    return np.asarray(arc_cost) + np.asarray(cost_to_goal)
